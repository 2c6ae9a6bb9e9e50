"""The run tables of the README and ``docs/results/*.md`` are what ``scripts/summarize_runs.py``,
``scripts/check_targets.py``, ``scripts/error_tails.py --markdown`` and ``scripts/stall_rescue.py --markdown`` write
from ``results/``: each file holds the output of every command it quotes."""

from __future__ import annotations

import contextlib
import io
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
sys.path.insert(0, str(ROOT / "scripts"))

import check_targets  # noqa: E402
import error_tails  # noqa: E402
import stall_rescue  # noqa: E402
import summarize_runs  # noqa: E402


def quoted(pattern: str) -> list[tuple[str, str, object]]:
    """``(file name, its text, match)`` for every match of ``pattern`` in the README and the docs."""
    found = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        found += [(doc.name, text, match) for match in re.findall(pattern, text)]
    return found


RUN_FOLDERS = r"(?:results/(?:run_records|policies)/\S+\s*)+"


def assert_quoted_outputs(script: str, options: str, main) -> None:
    """Every `python scripts/<script> <options> results/...` quoted in the docs: what ``main`` prints from those
    arguments (the ``results/`` paths made absolute) is in the file that quotes it, line by line."""
    commands = quoted(rf"`python scripts/{re.escape(script)} ({options}{RUN_FOLDERS})`")
    assert commands, f"the docs quote no {script} command"
    for name, text, command in commands:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            main([p if not p.startswith("results/") else str(ROOT / p) for p in command.split()])
        for line in out.getvalue().splitlines():
            assert line in text, f"{name} differs from `{script} {command}`: missing {line!r}"


def test_readme_run_tables_match_results():
    assert_quoted_outputs("summarize_runs.py", r"(?:--track |--cross |--accuracy |--arms |--contacts )?"
                          r"(?:--eval-file \S+ )?", summarize_runs.main)


def test_readme_target_tables_match_results():
    assert_quoted_outputs("check_targets.py", r"(?:--task \S+ )?(?:--eval-file \S+ )*", check_targets.main)


def test_readme_error_tail_tables_match_results():
    commands = quoted(r"`python scripts/error_tails.py --markdown (results/\S+) (results/\S+)`")
    assert commands, "the docs quote no error_tails --markdown command"
    for name, text, (alone, behind) in commands:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            error_tails.main(["--markdown", str(ROOT / alone), str(ROOT / behind)])
        for line in out.getvalue().splitlines():
            assert line in text, f"{name} differs from `error_tails.py --markdown {alone} {behind}`: {line!r}"


def test_readme_stall_rescue_tables_match_results():
    commands = quoted(r"`python scripts/stall_rescue.py --markdown ((?:results/\S+\s*)+)`")
    assert commands, "the docs quote no stall_rescue --markdown command"
    for name, text, command in commands:
        for line in stall_rescue.markdown([str(ROOT / p) for p in command.split()]).splitlines():
            assert line in text, f"{name} differs from `stall_rescue.py --markdown {command}`: missing {line!r}"


def test_readme_comparison_tables_match_results():
    readme = (ROOT / "README.md").read_text()
    tables = sorted((ROOT / "results" / "compare").glob("*/compare.md"))
    assert tables, "no results/compare/<task>/compare.md"
    for table in tables:
        for line in table.read_text().splitlines():
            if line.startswith("|") or line.startswith("Significant"):
                assert line in readme, f"README differs from {table.relative_to(ROOT)}: missing {line!r}"


def test_accuracy_rows_count_the_collided_episodes():
    metrics = {"episodes": 10000, "pos_error_mm_mean": 3.0, "pos_error_mm_median": 1.18, "success_rate_1mm": 0.3975,
               "success_rate_10mm": 0.9807, "collision_rate": 0.0003, "self_collision_rate": 0.0001,
               "per_arm": {"arm_0": {"pos_error_mm_mean": 3.8}, "arm_1": {"pos_error_mm_mean": 2.2}}}
    assert summarize_runs.accuracy_row("r", metrics) == (
        "| r | 10,000 | 3.00 (3.80 / 2.20) | 1.18 | 39.8 % | 98.1 % | 3 | 1 |")


def test_a_missing_eval_file_is_a_clear_error(tmp_path, capsys):
    try:
        summarize_runs.main(["--accuracy", "--eval-file", "eval_10000_episodes.json", str(tmp_path)])
    except SystemExit as exc:
        assert exc.code == 2
    else:
        raise AssertionError("a run folder without the file must be refused")
    err = capsys.readouterr().err
    assert "no eval_10000_episodes.json" in err and f"marl-arms eval {tmp_path}" in err


def test_cross_rows_add_the_episode_success_and_leave_it_empty_where_unmeasured():
    block = {"pos_error_mm_mean": 2.0, "success_rate_10mm": 0.9, "collision_rate": 0.01,
             "per_arm": {"arm_0": {"pos_error_mm_mean": 1.0}, "arm_1": {"pos_error_mm_mean": 3.0}}}
    metrics = {**block, "self_collision_rate": 0.0, "success_10mm_no_collision_rate": 0.875, "iterations": 5,
               "env_steps": 1000, "with_safety_filter": {**block, "safety_filter_interventions": 0.001}}
    cells = summarize_runs.cross_row("r", metrics).split(" | ")
    assert len(cells) == summarize_runs.CROSS_HEADER.count(" | ") + 1
    assert cells[7] == "87.5 %" and cells[11] == "" and cells[12] == "0.10 % |"


def test_the_arms_table_is_one_run_per_arm_alone_and_behind_the_filter(tmp_path, capsys):
    arm = {"pos_error_mm_mean": 3.0, "pos_error_mm_median": 1.0, "pos_error_mm_p95": 9.0, "success_rate_1mm": 0.5,
           "success_rate_5mm": 0.9, "success_rate_10mm": 0.97, "self_collision_rate": 0.0, "paper_accuracy": 0.99}
    alone = {**arm, "collision_rate": 0.001, "min_clearance_m": 0.0098, "per_arm": {"arm_0": arm, "arm_1": {
        **arm, "pos_error_mm_mean": 5.0}}}
    lines = summarize_runs.arms_table(alone)
    assert "| final error mean (mm) | 3.00 | 3.00 | 5.00 |  |  |  |" in lines
    assert "| minimum clearance (mm) | 9.8 |  |  |  |  |  |" in lines and not any("filter changed" in s for s in lines)
    lines = summarize_runs.arms_table({**alone, "with_safety_filter": {**alone, "safety_filter_interventions": 3e-4}})
    assert "| success within 10 mm | 97.0% | 97.0% | 97.0% | 97.0% | 97.0% | 97.0% |" in lines
    assert lines[-1] == "| steps the filter changed |  |  |  | 0.03% |  |  |"
    try:
        summarize_runs.main(["--arms", str(tmp_path), str(tmp_path)])
    except SystemExit as exc:
        assert exc.code == 2 and "--arms makes the table of one run, got 2" in capsys.readouterr().err
    else:
        raise AssertionError("--arms with two runs must be refused")


def test_contact_rows_give_the_rate_its_bound_and_the_chance_of_none_in_10000(tmp_path, capsys):
    metrics = {"episodes": 100_000, "pos_error_mm_mean": 3.0, "collision_rate": 0.0002, "success_rate_10mm": 0.98,
               "per_arm": {"arm_0": {"pos_error_mm_mean": 3.8}, "arm_1": {"pos_error_mm_mean": 2.2}},
               "collision_episodes": 20, "self_collision_episodes": 12, "contact_episodes": 30,
               "contact_rate_upper": 4.06e-4}
    assert summarize_runs.contacts_row("r", metrics) == (
        "| r | 100,000 | 3.00 (3.80 / 2.20) | 20 | 12 | 30 | 3.0 | 4.1 | 5.0 % |")  # 0.9997 ** 10,000 = 0.0498
    (tmp_path / "eval.json").write_text('{"episodes": 10}')
    try:
        summarize_runs.main(["--contacts", str(tmp_path)])
    except SystemExit as exc:
        assert exc.code == 2 and "no contact counts in this evaluation" in capsys.readouterr().err
    else:
        raise AssertionError("a coal evaluation has no contact counts: --contacts must refuse it")
