"""``analysis.summarize_runs --success``: the reach targets' row of one evaluation."""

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
