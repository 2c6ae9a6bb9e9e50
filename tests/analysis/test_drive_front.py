"""``analysis.drive_front``: the Pareto front of error against energy, its table and plot."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from analysis import drive_front


def _run(tmp_path: Path, name: str, error: float, energy: float) -> Path:
    run = tmp_path / name
    run.mkdir()
    (run / "eval.json").write_text(json.dumps({"pos_error_mm_mean": error, "energy_j_mean": energy,
                                               "effort_mean": 600.0, "time_to_rest_steps_mean": 50.0}))
    return run


def test_the_front_keeps_the_runs_no_other_beats_in_both(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    runs = [_run(tmp_path, "a", 3.0, 26.0), _run(tmp_path, "b", 3.5, 18.0), _run(tmp_path, "c", 4.0, 20.0)]
    assert drive_front.on_front(drive_front.read_points(runs, "eval.json")) == [True, True, False]
    drive_front.main([*map(str, runs), "--markdown", "--out", str(tmp_path / "front.png")])
    out = capsys.readouterr().out
    assert "| b | 3.50 | 18.0 | 600 | 50.0 | yes |" in out and "| c | 4.00 | 20.0 | 600 | 50.0 |  |" in out
    assert (tmp_path / "front.png").stat().st_size > 1000


def test_an_evaluation_without_drive_figures_is_refused(tmp_path: Path) -> None:
    run = tmp_path / "old"
    run.mkdir()
    (run / "eval.json").write_text(json.dumps({"pos_error_mm_mean": 3.0}))
    with pytest.raises(SystemExit):
        drive_front.main([str(run), "--markdown"])


def test_references_are_drawn_beside_the_front_and_a_missing_one_is_refused(tmp_path: Path) -> None:
    runs = [_run(tmp_path, "a", 3.0, 26.0), _run(tmp_path, "b", 3.5, 18.0)]
    ik = _run(tmp_path, "ik", 0.3, 19.0) / "eval.json"
    drive_front.main([*map(str, runs), "--reference", str(ik), "--out", str(tmp_path / "front.png")])
    assert (tmp_path / "front.png").stat().st_size > 1000
    assert drive_front.read_point(ik, "ik")["energy_j"] == 19.0
    with pytest.raises(SystemExit):
        drive_front.main([*map(str, runs), "--reference", str(tmp_path / "none.json"), "--markdown"])
