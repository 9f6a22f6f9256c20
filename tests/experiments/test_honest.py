"""Honest by construction: every registered method runs with the truth out of its reach.

A method is given the frames, the camera, the body model and the first pose; besides those
only what its ``Method.reads`` declares (the true constraint description for the
"constrained" methods, the prior for "estimated"). Everything else is an object that
records and refuses any use, and the sequence's files cannot be rendered or loaded while a
method runs, so its later qpos, depth and segmentation are out of reach.

Short clips at 160x120 keep this well under a minute (measured 20 s): 12 frames of the ski
(the slope estimate converges there), 24 of door-full (its circle is too short an arc there
to estimate, which the method must say, while the planted feet still hold).
"""

import dataclasses

import numpy as np
import pytest

import geotrack
import sim_scenes
from experiments import methods as registry
from experiments.runner import evaluate_sequence


class TruthRead(AssertionError):
    pass


class _Unreadable:
    """Stands in for an input a method must not read: every use is logged and raises."""

    def __init__(self, what: str, log: list):
        object.__setattr__(self, "_what", what)
        object.__setattr__(self, "_log", log)

    def _refuse(self, *args, **kwargs):
        self._log.append(self._what)
        raise TruthRead(f"a method read {self._what}")

    __getattr__ = __iter__ = __len__ = __bool__ = __getitem__ = __contains__ = _refuse
    __array__ = __eq__ = __hash__ = __call__ = _refuse


class _UnreadableLocus(_Unreadable):
    """A true locus: passes SiteConstraint's check, refuses any use after that."""

    def linear_rows(self, points):
        self._refuse()


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("GEOTRACK_CACHE", str(tmp_path_factory.mktemp("honest_cache")))
    out = {
        "ski": sim_scenes.render("ski", n_frames=12, width=160, height=120),
        "door-full": sim_scenes.render("door-full", n_frames=24, width=160, height=120),
    }
    mp.undo()
    return out


@pytest.fixture
def sealed(monkeypatch):
    """While a method runs, no sequence can be rendered or read back from disk."""
    log: list = []

    def refuse(*args, **kwargs):
        log.append("a sequence file or render")
        raise TruthRead("a method tried to render or load a sequence")

    for name in ("render", "render_motion"):
        monkeypatch.setattr(sim_scenes, name, refuse)
    monkeypatch.setattr(sim_scenes.Sequence, "load", refuse)
    return log


def _context(seq, reads, log, constraints=None) -> registry.MethodContext:
    """What a user has, copied out of ``seq``; undeclared inputs unreadable."""
    model = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
    if constraints is None:
        constraints = (
            tuple(seq.constraints)
            if "constraints" in reads
            else _Unreadable("the true constraints", log)
        )
    prior = tuple(seq.prior) if "prior" in reads else _Unreadable("the prior", log)
    return registry.MethodContext(
        frames=np.array(seq.frames),
        camera=geotrack.Camera.from_dict(seq.camera.to_dict()),
        model=model,
        q0=np.array(seq.qpos[0]),
        constraints=constraints,
        prior=prior,
    )


def test_every_method_declares_what_it_reads():
    for m in registry.METHODS.values():
        assert m.reads <= registry.CONSTRAINTS | registry.PRIOR, m.name
    assert registry.METHODS["estimated"].reads == registry.PRIOR
    assert "constraints" not in registry.METHODS["paper-gradient"].reads


def test_gradient_only_reads_the_constraints_as_checks_only(clips):
    # "gradient" gets the scene's constraints as checks: they make its status (off_locus),
    # never its track, which is the one made without them.
    seq = clips["door-full"]
    method = registry.METHODS["gradient"]
    with_them = method.fn(_context(seq, method.reads, []))
    without = method.fn(dataclasses.replace(_context(seq, method.reads, []), constraints=()))
    np.testing.assert_array_equal(with_them.qpos, without.qpos)
    assert np.isnan(without.diagnostics["check_distance_m"]).all()
    assert np.isfinite(with_them.diagnostics["check_distance_m"]).all()


@pytest.mark.parametrize("scene", ["ski", "door-full"])
@pytest.mark.parametrize("name", list(registry.METHODS))
def test_method_runs_without_the_truth(name, scene, clips, sealed):
    seq = clips[scene]
    log: list = []
    method = registry.METHODS[name]
    ctx = _context(seq, method.reads, log)
    out = method.fn(ctx)
    assert log == [] and sealed == []
    T, nq = seq.qpos.shape
    assert out.qpos.shape == (T, nq) and np.all(np.isfinite(out.qpos))
    np.testing.assert_array_equal(out.qpos[0], seq.qpos[0])  # the given first pose
    assert len(out.status) == T and out.seconds.shape == (T,)


def test_estimated_uses_the_prior_only(clips, sealed):
    """The true loci are present but refuse any use; the result is the one of the normal
    run that has them within reach, so they do not shape it."""
    seq = clips["ski"]
    log: list = []
    constraints = tuple(
        geotrack.SiteConstraint(c.site, _UnreadableLocus("a true locus", log), c.weight)
        for c in seq.constraints
    )
    out = registry.METHODS["estimated"].fn(_context(seq, registry.PRIOR, log, constraints))
    assert log == []
    # ski: one plane shared by the four ski sites (the prior), estimated from a
    # gradient-only start; its rounds are scored elsewhere against the true plane.
    assert {r["site"] for r in out.surfaces} == {"+".join(seq.prior[0].sites)}
    assert "CONVERGED" in out.note
    normal = evaluate_sequence(seq, methods=["estimated"], progress=False)["estimated"].output
    np.testing.assert_array_equal(out.qpos, normal.qpos)


def test_estimated_holds_the_planted_feet_where_the_first_pose_puts_them(clips, sealed):
    seq = clips["door-full"]
    log: list = []
    ctx = _context(seq, registry.PRIOR, log)
    out = registry.METHODS["estimated"].fn(ctx)
    assert log == []
    (feet,) = [p for p in seq.prior if p.family == "point"]
    start = ctx.model.site_positions(ctx.q0, feet.sites)
    moved = [ctx.model.site_positions(q, feet.sites) - start for q in out.qpos]
    # Fixed points are weighted rows beside the image rows, so they hold to first order, not
    # exactly: measured 0.8 um at most (2026-12-15, this clip); bar 10 um.
    assert np.max(np.linalg.norm(moved, axis=2)) < 1e-5
    # Seed 0's door starts to open at frame 17: in 24 frames the hand moves 3.9 mm, too
    # short an arc for a circle. The method says so and claims no surface.
    assert out.note.startswith("grip_r: DEGENERATE") and out.surfaces == ()
