"""The render cache survives damage, crashes and interrupts (issue: nothing lost, nothing
silent): damaged files are rendered again with one log line, temporary files of dead
writers are removed, a handled SIGTERM/SIGINT leaves none, files honour the umask, the key
covers the code, MuJoCo and the GL backend, and ``python -m sim_scenes cache`` lists and
clears it.

Every test that damages a file works in its own temporary cache directory.
"""

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

import sim_scenes
from geotrack import GeoTrackError
from sim_scenes import _cache, sequence
from sim_scenes.__main__ import main

ROOT = Path(__file__).resolve().parents[2]
SMALL = {"n_frames": 2, "width": 64, "height": 48}
posix_only = pytest.mark.skipif(os.name != "posix", reason="POSIX signals")


@pytest.fixture
def own_cache(tmp_path, monkeypatch):
    path = tmp_path / "cache"
    monkeypatch.setenv("GEOTRACK_CACHE", str(path))
    return path


def _env(cache: Path, **extra) -> dict:
    return {**os.environ, "GEOTRACK_CACHE": str(cache), "PYTHONPATH": str(ROOT), **extra}


def _member_data(path: Path, name: str) -> tuple[int, int]:
    """Offset and length of member ``name``'s compressed bytes in the zip at ``path``."""
    with zipfile.ZipFile(path) as z:
        info = z.getinfo(name)
    with open(path, "rb") as f:
        f.seek(info.header_offset)
        header = f.read(30)
    start = info.header_offset + 30 + int.from_bytes(header[26:28], "little")
    return start + int.from_bytes(header[28:30], "little"), info.compress_size


def _damage(path: Path, how: str) -> None:
    data = bytearray(path.read_bytes())
    if how == "empty":
        data = bytearray()
    elif how == "truncated":
        data = data[: len(data) // 2]
    elif how == "bit-flip":
        start, size = _member_data(path, "frames.npy")
        data[start + size // 2] ^= 0x10
    path.write_bytes(bytes(data))


@pytest.fixture(scope="module")
def small_entry(tmp_path_factory):
    """A cache entry (relative path, file bytes) of a 2-frame render, and its Sequence."""
    root = tmp_path_factory.mktemp("small_cache")
    mp = pytest.MonkeyPatch()
    mp.setenv("GEOTRACK_CACHE", str(root))
    seq = sim_scenes.render("ski", seed=11, **SMALL)
    mp.undo()
    (path,) = (root / "sequences").glob("*.npz")
    return path.relative_to(root), path.read_bytes(), seq


@pytest.mark.parametrize("how", ["empty", "truncated", "bit-flip"])
def test_a_damaged_cache_file_is_rendered_again_with_one_log_line(
    own_cache, small_entry, caplog, how
):
    relative, data, seq = small_entry
    path = own_cache / relative
    path.parent.mkdir(parents=True)
    path.write_bytes(data)
    _damage(path, how)
    with pytest.raises(GeoTrackError, match="is damaged or not a sequence file"):
        sim_scenes.Sequence.load(path)
    with caplog.at_level("WARNING", logger="sim_scenes"):
        again = sim_scenes.render("ski", seed=11, **SMALL)
    (record,) = caplog.records
    assert record.getMessage().startswith(f"re-rendering: cached sequence {path} is unreadable")
    assert "\n" not in record.getMessage()
    assert np.array_equal(again.frames, seq.frames)
    assert np.array_equal(sim_scenes.Sequence.load(path).frames, seq.frames)  # renewed


def test_no_single_bit_flip_loads_as_different_data(scene_cache, tmp_path):
    """zip stores a CRC-32 of every member and np.load reads each array whole, so the
    check runs: a flipped bit anywhere raises GeoTrackError or changes nothing (a bit in
    an unused header field, such as a time stamp). Measured on 3,000 random flips of this
    15 kB file: 2,936 errors, 64 unchanged, 0 silent changes (before members were checked
    against the known names, 5 flips in a member's name read as "no depth")."""
    seq = sim_scenes.render("ski", seed=0, **SMALL)
    path = seq.save(tmp_path / "seq.npz")
    clean = path.read_bytes()
    rng = np.random.default_rng(1234)
    outcomes = {"error": 0, "unchanged": 0}
    for pos in rng.integers(0, len(clean), 200):
        data = bytearray(clean)
        data[pos] ^= 1 << int(rng.integers(8))
        path.write_bytes(bytes(data))
        try:
            back = sim_scenes.Sequence.load(path)
        except GeoTrackError:
            outcomes["error"] += 1
            continue
        for name in ("frames", "qpos", "depth", "segmentation"):
            assert np.array_equal(getattr(back, name), getattr(seq, name)), (pos, name)
        assert back.metadata() == seq.metadata(), pos
        outcomes["unchanged"] += 1
    assert outcomes["error"] > 150  # most bytes are compressed data


@pytest.mark.parametrize(
    "content",
    [b"not a sequence\n", b"PK\x03\x04" + bytes(100), b"\x93NUMPY"],
    ids=["text", "zip-header", "npy-header"],
)
def test_foreign_files_are_refused_in_one_line(tmp_path, content):
    path = tmp_path / "x.npz"
    path.write_bytes(content)
    with pytest.raises(GeoTrackError, match="is damaged or not a sequence file") as err:
        sim_scenes.Sequence.load(path)
    assert "\n" not in str(err.value)


def _dead_pid() -> int:
    argv = [sys.executable, "-c", "import os; print(os.getpid())"]
    return int(subprocess.run(argv, check=True, capture_output=True, text=True).stdout)


@posix_only
def test_stale_temporary_files_are_those_no_writer_will_finish(tmp_path):
    host = sequence._HOST
    dead = tmp_path / f".ski-a.npz.{_dead_pid()}@{host}.0123abcd.tmp"
    alive = tmp_path / f".ski-b.npz.{os.getpid()}@{host}.0123abcd.tmp"
    other_host = tmp_path / f".ski-c.npz.{_dead_pid()}@elsewhere.0123abcd.tmp"
    old_name = tmp_path / ".door-d.npz.orvcxayw.tmp"  # the name before the writer's pid
    old_alive = tmp_path / f".ski-e.npz.{os.getpid()}@{host}.0123abcd.tmp"
    kept = [tmp_path / "ski-f.npz", tmp_path / ".keep", tmp_path / "notes.tmp"]
    for p in [dead, alive, other_host, old_name, old_alive, *kept]:
        p.write_bytes(b"x")
    two_hours_ago = time.time() - 7200
    for p in (old_name, old_alive):
        os.utime(p, (two_hours_ago, two_hours_ago))
    assert sequence.stale_temporary_files(tmp_path) == sorted([dead, old_name, old_alive])
    assert sequence.stale_temporary_files(tmp_path / "missing") == []


@posix_only
def test_opening_the_cache_removes_stale_temporary_files(own_cache):
    sim_scenes.render("ski", seed=12, **SMALL)
    directory = own_cache / "sequences"
    orphan = directory / f".ski-x.npz.{_dead_pid()}@{sequence._HOST}.0123abcd.tmp"
    orphan.write_bytes(bytes(1000))
    sim_scenes.render("ski", seed=12, **SMALL)  # a cache hit
    assert not orphan.exists()
    assert [p.name for p in directory.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_written_files_honour_the_umask(tmp_path, umask, mode):
    previous = os.umask(umask)
    try:
        sequence.atomic_write(tmp_path / "f.bin", lambda f: f.write(b"x"))
    finally:
        os.umask(previous)
    assert (tmp_path / "f.bin").stat().st_mode & 0o777 == mode


def test_an_exception_while_writing_leaves_no_file(tmp_path):
    def interrupted(f):
        f.write(b"partial")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sequence.atomic_write(tmp_path / "f.bin", interrupted)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
@pytest.mark.parametrize("signum", ["SIGINT", "SIGTERM"])
def test_a_signal_during_a_write_waits_for_it_then_leaves_no_file(tmp_path, signum):
    # A signal inside np.savez's ZipFile.close made the close raise a ValueError of its
    # own (hiding the interrupt) and print a traceback when collected; now it waits.
    import signal
    import time

    from sim_scenes._signals import terminate_raises

    finished = []

    def write(f):
        os.kill(os.getpid(), getattr(signal, signum))
        time.sleep(0.05)  # an undeferred handler would have raised by now
        f.write(b"whole")
        finished.append(True)

    # Python's own Ctrl-C handler, even when the test runner was started with SIGINT ignored
    # (a background job: the signal would then do nothing, and the test would fail)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with terminate_raises(), pytest.raises(KeyboardInterrupt):
            sequence.atomic_write(tmp_path / "f.bin", write)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert finished == [True]
    assert list(tmp_path.iterdir()) == []


# A save slow enough to be signalled in the middle: 48 incompressible 640x480 frames
# (~44 MB; zlib takes ~1 s on this machine).
_SAVE_SCRIPT = """
import signal, sys
import numpy as np
from geotrack import Camera
from sim_scenes._signals import Terminated, terminate_raises
from sim_scenes.sequence import Sequence

rng = np.random.default_rng(0)
K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
seq = Sequence(
    frames=rng.integers(0, 256, (48, 480, 640, 3), dtype=np.uint8),
    qpos=np.tile([0, 0, 1, 1, 0, 0, 0.0], (48, 1)),
    joint_names=["root"], fps=30.0, camera=Camera(K, np.eye(3), np.zeros(3), 640, 480),
    body_xml="<mujoco/>", scene_xml="<mujoco/>",
)
signal.signal(signal.SIGINT, signal.default_int_handler)  # even if the parent ignores it
handled = sys.argv[2] == "handled"
try:
    if handled:
        with terminate_raises():
            seq.save(sys.argv[1])
    else:
        seq.save(sys.argv[1])
except KeyboardInterrupt as stop:
    print("terminated" if isinstance(stop, Terminated) else "interrupted", file=sys.stderr)
    sys.exit(getattr(stop, "exit_code", 130))
"""


def _signal_during_save(directory: Path, argv: list[str], env: dict, signum: int):
    """Start ``argv``, send ``signum`` once a temporary file in ``directory`` has data;
    returns (returncode, stderr, whether the signal was sent)."""
    proc = subprocess.Popen(argv, env=env, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    sent = False
    deadline = time.monotonic() + 240
    while proc.poll() is None and time.monotonic() < deadline:
        temps = list(directory.glob(".*.tmp")) if directory.is_dir() else []
        if any(t.exists() and t.stat().st_size > 0 for t in temps):
            proc.send_signal(signum)
            sent = True
            break
        time.sleep(0.002)
    _, err = proc.communicate(timeout=240)
    return proc.returncode, err, sent


@posix_only
@pytest.mark.parametrize(
    ("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["TERM", "INT"]
)
def test_a_signal_during_a_save_leaves_no_temporary_file(tmp_path, signum, code):
    target = tmp_path / "seq.npz"
    argv = [sys.executable, "-c", _SAVE_SCRIPT, str(target), "handled"]
    rc, err, sent = _signal_during_save(tmp_path, argv, _env(tmp_path), signum)
    assert sent, err
    assert rc == code, err
    assert list(tmp_path.iterdir()) == [], err  # neither a temporary nor a partial file
    assert "Traceback" not in err


@posix_only
def test_a_temporary_file_of_a_killed_writer_is_removed_when_the_cache_opens(own_cache):
    """SIGKILL cannot be handled (nor can SIGTERM outside terminate_raises: today's
    behaviour for library users): the temporary file stays until the cache is opened."""
    directory = own_cache / "sequences"
    directory.mkdir(parents=True)
    argv = [sys.executable, "-c", _SAVE_SCRIPT, str(directory / "ski-x.npz"), "unhandled"]
    rc, err, sent = _signal_during_save(directory, argv, _env(own_cache), signal.SIGTERM)
    assert sent and rc == -signal.SIGTERM, err
    (orphan,) = directory.glob(".*.tmp")
    assert orphan.stat().st_size > 0
    assert [path for path, _ in _cache.remove_stale_temporary_files()] == [orphan]
    assert list(directory.iterdir()) == []


@posix_only
@pytest.mark.slow
def test_sigterm_during_the_cli_s_cache_save(tmp_path):
    """The real command: ``python -m sim_scenes render`` SIGTERMed while it writes the
    cache entry ends with one line and exit code 143 and leaves no temporary file (before
    this change: exit -15, a ``.ski-<key>.npz.<rand>.tmp`` left for ever)."""
    cache = tmp_path / "cache"
    argv = [sys.executable, "-m", "sim_scenes", "render", "ski", "--frames", "8"]
    argv += ["--out", str(tmp_path / "out")]
    rc, err, sent = _signal_during_save(cache / "sequences", argv, _env(cache), signal.SIGTERM)
    assert sent, err
    assert rc == 143, err
    assert err.strip().splitlines()[-1] == (
        "python -m sim_scenes: terminated; no partly written file was left"
    )
    assert "Traceback" not in err
    assert list((cache / "sequences").glob(".*")) == []
    assert not (tmp_path / "out" / "ski.npz").exists()


def test_the_cli_renders_a_damaged_cache_file_again(tmp_path, small_entry):
    """Subprocess: a truncated cache file costs one warning line and a render, never a
    traceback (before: BadZipFile traceback on every run until the file was deleted)."""
    relative, data, _ = small_entry
    cache = tmp_path / "cache"
    path = cache / relative  # the key is the same in every process
    path.parent.mkdir(parents=True)
    path.write_bytes(data[: len(data) // 2])
    argv = [sys.executable, "-m", "sim_scenes", "render", "ski", "--frames", "2", "--seed"]
    argv += ["11", "--width", "64", "--height", "48", "--out", str(tmp_path / "out")]
    proc = subprocess.run(argv, env=_env(cache), capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    warnings = [line for line in proc.stderr.splitlines() if "re-rendering" in line]
    assert len(warnings) == 1 and "is damaged or not a sequence file" in warnings[0]
    assert "Traceback" not in proc.stderr
    assert sim_scenes.Sequence.load(path).n_frames == 2


_KEY_SCRIPT = """
import json, sys
import sim_scenes
from sim_scenes import _cache
config = json.loads(sys.argv[1])
print(_cache.key(config))
"""
_CONFIG = {
    "scene": "ski",
    "seed": 3,
    "n_frames": 10,
    "width": 64,
    "height": 48,
    "fps": 30.0,
    "noise_sigma": 0.0,
    "shading": True,
}


def _key_in_subprocess(**env) -> str:
    proc = subprocess.run(
        [sys.executable, "-c", _KEY_SCRIPT, json.dumps(_CONFIG)],
        env={**_env(Path("unused")), **env},
        capture_output=True,
        text=True,
        check=True,
        cwd="/",
    )
    return proc.stdout.strip()


def test_the_key_is_the_same_in_every_process_and_differs_per_gl_backend():
    here = _cache.key(_CONFIG)
    assert _key_in_subprocess(MUJOCO_GL=os.environ["MUJOCO_GL"]) == here
    assert _key_in_subprocess(MUJOCO_GL=os.environ["MUJOCO_GL"], PYTHONHASHSEED="7") == here
    other = "osmesa" if os.environ["MUJOCO_GL"] != "osmesa" else "egl"
    assert _key_in_subprocess(MUJOCO_GL=other) != here


def test_the_key_differs_per_blas_kernels(monkeypatch):
    # Renders made with other kernels (numpy loaded before geotrack: OpenBLAS's own choice)
    # are kept apart; Sandybridge's kernels run on every CPU the reference ones run on.
    from threadpoolctl import threadpool_info

    if _cache.blas_kernels() is not None or not threadpool_info():
        pytest.skip("this process does not compute with the reference kernels")
    here = _cache.key(_CONFIG)
    gl = os.environ["MUJOCO_GL"]
    assert _key_in_subprocess(MUJOCO_GL=gl, OPENBLAS_CORETYPE="Sandybridge") != here
    monkeypatch.setattr(_cache, "blas_kernels", lambda: "openblas SkylakeX")
    assert _cache.key(_CONFIG) != here


def test_the_key_changes_with_mujoco_and_config(monkeypatch):
    import mujoco

    here = _cache.key(_CONFIG)
    assert _cache.key({**_CONFIG, "variant_of": "door", "attempt": 2}) == here  # extras
    assert _cache.key({**_CONFIG, "seed": 4}) != here
    monkeypatch.setattr(mujoco, "__version__", "0.0.1")
    assert _cache.key(_CONFIG) != here


def test_the_key_covers_the_geotrack_modules_a_render_imports():
    closure = {p.name for p in _cache.render_sources() if p.parent.name == "geotrack"}
    # what the scenes build their constraints, cameras and priors with
    assert {"_gl.py", "camera.py", "errors.py", "prior.py", "surfaces.py"} <= closure
    # the tracker does not decide a single pixel: editing it keeps the cached renders
    assert not closure & {"tracker.py", "fusion.py", "visibility.py", "__init__.py"}
    # nor do the command line and the export of finished sequences (videos)
    own = {p.name for p in _cache.render_sources() if p.parent.name == "sim_scenes"}
    assert not own & {"__main__.py", "export.py", "_signals.py", "_cache.py"}
    assert "door.py" in own


def test_the_closure_follows_imports_of_every_form(tmp_path):
    src = tmp_path / "mod.py"
    src.write_text(
        "import geotrack.camera\n"
        "from geotrack import surfaces, track\n"
        "def f():\n    from geotrack.fitting import fit_plane\n"
    )
    names = {p.name for p in _cache._geotrack_closure([src])}
    # fitting.py imports camera and surfaces itself, camera.py reads its files with io.py;
    # `track` is an attribute, not a file
    assert names == {"camera.py", "surfaces.py", "fitting.py", "errors.py", "io.py"}


def test_cache_list_and_clear(own_cache, capsys):
    sim_scenes.render("ski", seed=13, **SMALL)
    directory = own_cache / "sequences"
    (current,) = directory.glob("*.npz")
    stale = directory / "door-0123456789abcdef01234567.npz"
    sequence.Sequence.load(current).save(stale)  # a key this code would not compute
    damaged = directory / "ski-76543210fedcba9876543210.npz"
    damaged.write_bytes(b"")
    old = time.time() - 3 * 86400
    os.utime(stale, (old, old))

    assert main(["cache", "list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"{directory}: 3 sequences, ")
    rows = {line.split()[0]: line for line in out[2:]}
    assert rows[current.stem.split("-")[1]].split()[1:3] == ["ski", "current"]
    assert rows["0123456789abcdef01234567"].split()[1:3] == ["door", "stale"]
    assert rows["76543210fedcba9876543210"].split()[1:3] == ["ski", "damaged"]
    assert rows[current.stem.split("-")[1]].endswith("seed 13, 2 frames, 64x48, noise 0.0, shading")

    assert main(["cache", "clear", "--older-than", "2"]) == 0
    out = capsys.readouterr().out
    assert f"removed {stale} (door, stale, " in out and str(damaged) not in out
    assert sorted(directory.glob("*.npz")) == sorted([current, damaged])

    assert main(["cache", "clear", "--stale"]) == 0
    assert f"removed {damaged} (ski, damaged, " in capsys.readouterr().out
    assert list(directory.glob("*.npz")) == [current]

    assert main(["cache", "clear"]) == 0
    out = capsys.readouterr().out
    assert f"removed {current} (ski, current, " in out
    assert out.splitlines()[-1].startswith(f"{directory}: removed ")
    assert list(directory.iterdir()) == []


def test_cache_commands_on_an_empty_cache_and_bad_input(own_cache, capsys):
    assert main(["cache", "list"]) == 0
    assert capsys.readouterr().out == f"{own_cache / 'sequences'}: 0 sequences, 0.0 MB\n"
    assert main(["cache", "clear", "--older-than", "-1"]) == 1
    err = capsys.readouterr().err
    assert "--older-than must be >= 0 days" in err and err.count("\n") == 1
