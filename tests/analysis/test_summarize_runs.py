"""``analysis.summarize_runs --success``, ``--drive`` and ``--obstacles``: the rows of one evaluation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from analysis import summarize_runs


def _metrics(**extra) -> dict:
    arm = {"pos_error_mm_mean": 2.0}
    return {"episodes": 10_000, "success_10mm_no_collision_rate": 0.95731, "success_rate_5mm": 0.9555,
            "pos_error_mm_mean": 3.0, "pos_error_mm_median": 1.18, "collision_rate": 0.0002,
            "self_collision_rate": 0.0003, "success_rate_10mm": 0.97, "per_arm": {"arm_0": arm, "arm_1": arm}, **extra}


METRICS = {"episodes": 1000, "success_10mm_no_collision_rate": 0.96, "pos_error_mm_mean": 3.0,
           "success_rate_10mm": 0.97, "collision_rate": 0.0,
           "per_arm": {"arm_0": {"pos_error_mm_mean": 4.0}, "arm_1": {"pos_error_mm_mean": 2.0}}}
"""One evaluation's figures without the drive or obstacle keys."""


def test_success_row_counts_contact_episodes() -> None:
    cells = summarize_runs.success_row("run", _metrics(contact_episodes=4)).strip("| ").split(" | ")
    assert cells == ["run", "10,000", "95.73 %", "95.55 %", "3.00 (2.00 / 2.00)", "1.18", "4"]


def test_success_row_without_a_union_count_sums_both_counts() -> None:
    assert summarize_runs.success_row("run", _metrics()).endswith("| 5 |")  # 2 inter-arm + 3 self


def test_success_table_reads_the_asked_file(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "eval_big.json").write_text(json.dumps(_metrics(contact_episodes=0)))
    summarize_runs.main(["--success", "--eval-file", "eval_big.json", str(tmp_path)])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == summarize_runs.SUCCESS_HEADER and lines[2].endswith("| 0 |") and len(lines) == 3


def test_drive_row_prices_the_motion_and_refuses_an_older_evaluation() -> None:
    metrics = {**METRICS, "energy_j_mean": 19.44, "effort_mean": 640.9, "peak_torque_share_mean": 0.389,
               "time_to_rest_steps_mean": 39.1}
    assert summarize_runs.drive_row("ik", metrics) == (
        "| ik | 1,000 | 3.00 (4.00 / 2.00) | 96.0 % | 19.4 | 641 | 38.9 % | 39.1 |")
    with pytest.raises(ValueError, match="no drive figures"):
        summarize_runs.drive_row("old", METRICS)


def test_obstacles_row_has_the_contacts_alone_and_behind_the_filter() -> None:
    obstacles = {"obstacle_collision_rate": 0.012, "any_contact_rate": 0.015, "min_obstacle_clearance_m": -0.0042}
    metrics = {**METRICS, **obstacles, "with_safety_filter": {**METRICS, **obstacles, "any_contact_rate": 0.0,
                                                              "success_10mm_no_collision_rate": 0.97}}
    assert summarize_runs.obstacles_row("s", metrics) == (
        "| s | 1,000 | 96.0 % | 3.00 (4.00 / 2.00) | 1.2 % | 1.5 % | -4.2 | 97.0 % | 0.0 % |")
    with pytest.raises(ValueError, match="no obstacle figures"):
        summarize_runs.obstacles_row("plain", METRICS)
