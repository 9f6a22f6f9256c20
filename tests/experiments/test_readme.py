"""README tables are generated from the result CSVs and must agree with them."""

from pathlib import Path

import pandas as pd
import pytest

from experiments import readme

ROOT = Path(__file__).resolve().parents[2]


def test_readme_tables_agree_with_the_result_csvs():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert {"ski-table", "door-table"} <= set(readme.blocks(text))
    stale = readme.check(ROOT / "README.md", ROOT / "results")
    assert stale == [], f"README blocks {stale} differ: run python -m experiments.readme"


def _results(tmp_path: Path) -> Path:
    (tmp_path / "results" / "door").mkdir(parents=True)
    pd.DataFrame(
        {
            "method": ["gradient", "constrained"],
            "mpjpe_mm": [0.4594, 0.3441],
            "site_err_mm": [43.01, 1.482],
            "lost_frame": [-1, 12],
            "note": ["", ""],
        }
    ).to_csv(tmp_path / "results" / "door" / "summary.csv", index=False)
    return tmp_path / "results"


def test_rewrite_regenerates_marked_blocks_and_leaves_the_rest(tmp_path):
    results = _results(tmp_path)
    text = "intro\n<!-- door-table -->\n| stale |\n<!-- /door-table -->\nafter\n"
    new = readme.rewrite(text, results)
    assert new.startswith("intro\n<!-- door-table -->\n| method | MPJPE (mm) | hand err (mm) |")
    assert "| constrained | 0.344 | 1.48 | 12 |" in new and new.endswith("after\n")
    path = tmp_path / "README.md"
    path.write_text(text)
    assert readme.check(path, results) == ["door-table"]
    assert readme.main(["--readme", str(path), "--results", str(results)]) == 0
    assert readme.check(path, results) == []
    assert readme.main(["--readme", str(path), "--results", str(results), "--check"]) == 0


def test_unknown_block_and_missing_csv_are_clear_errors(tmp_path, capsys):
    with pytest.raises(ValueError, match="unknown README block 'weather'"):
        readme.render_block("weather", tmp_path)
    path = tmp_path / "README.md"
    path.write_text("<!-- ski-table -->\n<!-- /ski-table -->\n")
    assert readme.main(["--readme", str(path), "--results", str(tmp_path), "--check"]) == 1
    err = capsys.readouterr().err
    assert "summary.csv is missing; make it with python -m experiments.run ski" in err


def test_a_benchmark_detector_block_reads_that_runs_table(tmp_path):
    from experiments import robustness

    frames = pd.DataFrame(
        {
            "run": ["door gradient"] * 3,
            "frame": [1, 2, 3],
            "status": ["DEGRADED", "OK", "OK"],
            "site_err_mm": [30.0, 1.0, 1.0],
            "mpjpe_mm": [1.0, 1.0, 1.0],
        }
    )
    (tmp_path / "bench").mkdir()
    robustness.detector_table(frames, by="run").to_csv(tmp_path / "bench" / "detector.csv")
    body = readme.render_block("bench-detector", tmp_path)
    assert "| door gradient | 3 | 1 | 2 | 100.0 % (1/1) | 0.0 % (0/2) |" in body
    with pytest.raises(FileNotFoundError, match="--out results/other"):
        readme.render_block("other-detector", tmp_path)


def test_a_matrix_block_reads_its_subdirectory(tmp_path):
    from experiments import robustness

    frames = pd.DataFrame(
        {
            "scene": "ski",
            "method": "constrained",
            "width": 640,
            "height": 480,
            "frame": [1, 2],
            "status": ["DEGRADED", "DEGRADED"],
            "site_err_mm": [30.0, 1.0],
            "mpjpe_mm": [1.0, 1.0],
        }
    )
    (tmp_path / "ablations" / "test_seeds").mkdir(parents=True)
    path = tmp_path / "ablations" / "test_seeds" / "robustness_all_detector_groups.csv"
    robustness.detector_groups(frames).to_csv(path, index=False)
    body = readme.render_block("test_seeds.groups-all", tmp_path)
    assert "| ski constrained 640x480 | 2 | 1 | 1 | 100.0 % (1/1) | 100.0 % (1/1) |" in body
    with pytest.raises(FileNotFoundError, match="all --out results/ablations/other"):
        readme.render_block("other.detector-all", tmp_path)
