"""``scripts/compare.py --quick`` end to end (tiny budget), its statistics, and the reference rows."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from trainers.cli import main
from trainers.compare import CompareSettings, markdown_table, mean_ci, reading, run_config, summarise_runs


def test_mean_ci_uses_student_t() -> None:
    mean, half = mean_ci([1.0, 2.0, 3.0])
    assert mean == 2.0
    assert half == pytest.approx(4.302653 * 1.0 / np.sqrt(3), rel=1e-6)  # t_{0.975, 2} · s / √n
    assert np.isnan(mean_ci([5.0])[1]) and mean_ci([float("nan"), 1.0])[0] == 1.0


def test_same_budget_for_every_trainer() -> None:
    settings = CompareSettings.quick()
    budgets = {t: (c.num_envs, c.iterations, c.runner["num_steps_per_env"], c.env["max_steps"])
               for t in ("mappo", "ippo", "joint") for c in [run_config(settings, t, 0)]}
    assert len(set(budgets.values())) == 1


def test_table_has_ci_and_reference_without() -> None:
    rows = [{"trainer": "mappo", "pos_error_mm_mean": v, "env_steps": 10} for v in (1.0, 2.0)]
    rows.append({"trainer": "ik", "pos_error_mm_mean": 0.5, "env_steps": 0})
    table = markdown_table(summarise_runs(rows), "header")
    assert "| mappo | 2 | 1.50 ± " in table and "| ik | 1 | 0.50 |" in table


def test_reading_names_what_differs_and_what_does_not() -> None:
    rows = [{"trainer": "mappo", "pos_error_mm_mean": m, "collision_rate": c} for m, c in ((1.0, 0.01), (1.1, 0.03))]
    rows += [{"trainer": "joint", "pos_error_mm_mean": m, "collision_rate": c} for m, c in ((9.0, 0.02), (9.1, 0.01))]
    rows.append({"trainer": "ik", "pos_error_mm_mean": 0.0, "collision_rate": 0.1})  # one row: not tested
    text = reading(rows)
    differs, same = text.split("; not in ")
    assert "joint vs mappo: differs in pos_error_mm_mean" in differs and "collision_rate" in same
    assert "ik" not in text


def test_the_budget_is_env_steps_unless_iterations_are_given() -> None:
    config = run_config(CompareSettings(), "mappo", 0)
    assert config.iterations == 204 and config.iterations * config.num_envs * 24 >= 5_000_000
    assert run_config(CompareSettings(iterations=3), "joint", 0).iterations == 3
    assert run_config(CompareSettings(), "mappo_lagrangian", 0).time_limit_minutes == 0.0


@pytest.mark.slow
def test_quick_compare_writes_results(tmp_path: Path) -> None:
    out = tmp_path / "results"
    args = ["compare", "--quick", "--with-ik", "--out", str(out), "--release-dir", str(tmp_path / "policies")]
    assert main(args) == 0
    for name in ("compare.md", "runs.csv", "runs.json", "summary.json", "final_pos_error_mm_vs_env_steps.png",
                 "final_pos_error_mm_vs_wall_time.png", "collision_rate_vs_env_steps.png",
                 "collision_rate_vs_wall_time.png"):
        assert (out / name).is_file(), name
    table = (out / "compare.md").read_text()
    alone, behind = table.split("**Behind the safety filter**")
    for trainer in ("mappo", "ippo", "joint", "ik", "planner"):  # ompl is in the test extra
        assert f"| {trainer} |" in alone and f"| {trainer} |" in behind
    assert "safety_filter_interventions" in behind and "safety_filter_interventions" not in alone
    assert "success_10mm_no_collision_rate" in alone and "success_10mm_no_collision_rate" in behind
    assert len(list((out / "rows").glob("*.json"))) == 3 * 2
    rows = {r["seed"]: r for r in json.loads((out / "runs.json").read_text())["runs"] if r["trainer"] == "joint"}
    released = json.loads((tmp_path / "policies" / "joint_reach" / "eval.json").read_text())
    median = min(rows.values(), key=lambda r: r["pos_error_mm_mean"])  # the lower middle of two seeds
    assert released["seed"] == median["seed"] and released["pos_error_mm_mean"] == median["pos_error_mm_mean"]
    assert released["with_safety_filter"]["pos_error_mm_mean"] == median["filtered_pos_error_mm_mean"]
    part = tmp_path / "part"  # a later sitting's report from the committed rows alone, one job missing
    shutil.copytree(out / "rows", part / "rows")
    (part / "rows" / "joint_reach_s1.json").unlink()
    assert main(["compare", "--quick", "--report-only", "--out", str(part)]) == 0
    report = (part / "compare.md").read_text()
    assert "Partial: 5 of 6 jobs finished" in report and "| joint | 1 |" in report and "| mappo | 2 |" in report
    assert not (part / "runs").exists()  # nothing trained
    runs = json.loads((out / "runs.json").read_text())["runs"]
    assert len(runs) == 3 * 2 + 2  # the trained runs, then the ik and planner reference rows
    assert {r["env_steps"] for r in runs if r["trainer"] not in ("ik", "planner")} == {16 * 2 * 24}
    with open(out / "runs.csv", encoding="utf-8") as handle:
        assert len(list(csv.DictReader(handle))) == 8


def test_bad_seeds_exit_2(tmp_path: Path) -> None:
    assert main(["compare", "--quick", "--seeds", "0", "--out", str(tmp_path)]) == 2


@pytest.mark.parametrize("flag, value", [("--env-steps", "0"), ("--iterations", "0")])
def test_bad_budget_exits_2_and_trains_nothing(tmp_path: Path, flag: str, value: str, capsys) -> None:
    assert main(["compare", flag, value, "--out", str(tmp_path / "out")]) == 2
    assert "--env-steps and --iterations must be >= 1" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
