"""``analysis/check_targets.py``: each target's figure and mark, the contact bound, bad input."""

from __future__ import annotations

import json

import pytest

from analysis import check_targets


def reach_metrics(episodes: int = 10_000, arm_means: tuple[float, float] = (2.9, 3.1), within_10mm: float = 0.97,
                  collisions: int = 0, self_collisions: int = 0, **extra: object) -> dict:
    per_arm = {f"arm_{i}": {"pos_error_mm_mean": m} for i, m in enumerate(arm_means)}
    return {"task": "reach", "episodes": episodes, "per_arm": per_arm, "success_rate_10mm": within_10mm,
            "collision_rate": collisions / episodes, "self_collision_rate": self_collisions / episodes, **extra}


def cells(row: str) -> list[str]:
    return row.strip("| ").split(" | ")


def test_zero_in_10000_is_the_bound_the_issue_names():
    assert check_targets.ZERO_IN_10000 == pytest.approx(2.9953e-4, rel=1e-3)


def test_reach_row_marks_each_target():
    row = cells(check_targets.target_row("r", "eval.json", reach_metrics(
        with_safety_filter={"safety_filter_interventions": 0.002})))
    assert row[:3] == ["r", "eval.json", "10,000"]
    assert row[3:] == ["2.90 ✓", "3.10 ✗", "97.0 % ✓", "0 (bound 3.0) ✓", "0.20 % ✗", "3 of 5"]


def test_one_contact_in_10000_misses_and_a_coal_count_is_the_sum():
    row = cells(check_targets.target_row("r", "f", reach_metrics(collisions=1, self_collisions=2)))
    assert row[6] == "3 (bound 7.8) ✗"
    assert row[-3:] == ["3 (bound 7.8) ✗", "", "2 of 4"]  # no with_safety_filter: an empty cell, not counted
    assert cells(check_targets.target_row("r", "f", reach_metrics()))[-3] == "0 (bound 3.0) ✓"


def test_a_larger_evaluation_meets_the_bound_with_a_few_contacts():
    few = reach_metrics(episodes=100_000, contact_episodes=15)
    many = reach_metrics(episodes=100_000, contact_episodes=25)
    assert check_targets.contact_bound(few) < check_targets.ZERO_IN_10000 < check_targets.contact_bound(many)
    assert cells(check_targets.target_row("r", "f", few))[6] == "15 (bound 2.3) ✓"
    assert cells(check_targets.target_row("r", "f", many))[6].endswith("✗")


def test_cross_row():
    metrics = {"task": "cross", "episodes": 1000, "success_10mm_no_collision_rate": 0.899, "collision_rate": 0.005,
               "with_safety_filter": {"collision_rate": 0.001, "safety_filter_interventions": 0.0003}}
    assert cells(check_targets.target_row("c", "eval.json", metrics))[3:] == [
        "89.9 % ✗", "0.5 % ✓", "0.1 % ✗", "0.03 % ✓", "2 of 4"]


def test_a_task_without_targets_is_an_error():
    with pytest.raises(ValueError, match="task='track'.*'cross', 'reach'"):
        check_targets.target_row("t", "f", {"task": "track", "episodes": 1})


def test_main_prints_a_row_per_run_and_file(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "eval.json").write_text(json.dumps(reach_metrics()))
    (run / "big.json").write_text(json.dumps(reach_metrics(episodes=100_000, contact_episodes=3)))
    check_targets.main(["--eval-file", "eval.json", "--eval-file", "big.json", str(run)])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == check_targets.header("reach") and len(lines) == 4
    assert lines[1].count("---") == lines[0].count(" | ") + 1
    assert [cells(line)[1] for line in lines[2:]] == ["eval.json", "big.json"]


def test_main_errors_name_the_file(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    with pytest.raises(SystemExit) as missing:
        check_targets.main([str(run)])
    assert missing.value.code == 2 and "no eval.json" in capsys.readouterr().err
    (run / "eval.json").write_text(json.dumps(reach_metrics()))
    with pytest.raises(SystemExit) as wrong:
        check_targets.main(["--task", "cross", str(run)])
    assert wrong.value.code == 2 and "task 'reach', not --task cross" in capsys.readouterr().err
