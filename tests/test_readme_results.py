"""The run tables of the docs are what ``analysis.summarize_runs``, ``analysis.check_targets``,
``analysis.error_tails --markdown`` and ``analysis.stall_rescue --markdown`` write from ``results/``: each page of
``docs/`` holds the output of every command it quotes, line by line, and the comparison tables are
``results/compare/<task>/compare.md`` as ``scripts/compare.py`` wrote them. The README's headline tables (one per
task, its lines too short for whole output lines) are checked cell by cell against the outputs of the commands quoted
above each of them.

The checks of quoted outputs read the committed run records (``-m notebook``); the helpers' own tests do not."""

from __future__ import annotations

import contextlib
import io
import re
import shlex
from pathlib import Path

import pytest

from analysis import check_targets, error_tails, stall_rescue, summarize_runs

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = [README, *sorted((ROOT / "docs").rglob("*.md"))]
COMPARISON_PAGE = ROOT / "docs" / "results" / "index.md"
"""The page that holds the comparisons' ``compare.md`` tables."""

def invocation(script: str) -> str:
    """The regex of ``python -m analysis.<script>``, then a space."""
    return rf"python -m analysis\.{script} "


def quoted(pattern: str) -> list[tuple[str, str, object]]:
    """``(file name, its text, match)`` for every match of ``pattern`` in the README and the docs."""
    found = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        found += [(str(doc.relative_to(ROOT)), text, match) for match in re.findall(pattern, text)]
    return found


RUN_FOLDERS = r"(?:results/(?:run_records|policies)/\S+\s*)+"


def absolute(args: list[str]) -> list[str]:
    """``args`` with the ``results/`` paths made absolute (so the helpers run from any working directory)."""
    return [p if not p.startswith("results/") else str(ROOT / p) for p in args]


def output(main, args: list[str]) -> str:
    """What ``main(args)`` prints."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        main(absolute(args))
    return out.getvalue()


def assert_quoted_outputs(script: str, options: str, main) -> None:
    """Every `python -m analysis.<script> <options> results/...` quoted in the docs: what ``main`` prints from those
    arguments is in the file that quotes it, line by line."""
    commands = quoted(rf"`{invocation(script)}({options}{RUN_FOLDERS})`")
    assert commands, f"the docs quote no {script} command"
    for name, text, command in commands:
        for line in output(main, command.split()).splitlines():
            assert line in text, f"{name} differs from `{script} {command}`: missing {line!r}"


@pytest.mark.notebook
def test_run_tables_match_results():
    assert_quoted_outputs("summarize_runs", r"(?:--track |--cross |--accuracy |--success |--arms |--contacts )?"
                          r"(?:--eval-file \S+ )?", summarize_runs.main)


@pytest.mark.notebook
def test_target_tables_match_results():
    assert_quoted_outputs("check_targets", r"(?:--task \S+ )?(?:--eval-file \S+ )*", check_targets.main)


@pytest.mark.notebook
def test_error_tail_tables_match_results():
    commands = quoted(rf"`{invocation('error_tails')}--markdown (results/\S+) (results/\S+)`")
    assert commands, "the docs quote no error_tails --markdown command"
    for name, text, (alone, behind) in commands:
        for line in output(error_tails.main, ["--markdown", alone, behind]).splitlines():
            assert line in text, f"{name} differs from `error_tails --markdown {alone} {behind}`: {line!r}"


@pytest.mark.notebook
def test_stall_rescue_tables_match_results():
    commands = quoted(rf"`{invocation('stall_rescue')}--markdown ((?:results/\S+\s*)+)`")
    assert commands, "the docs quote no stall_rescue --markdown command"
    for name, text, command in commands:
        for line in stall_rescue.markdown(absolute(command.split())).splitlines():
            assert line in text, f"{name} differs from `stall_rescue --markdown {command}`: missing {line!r}"


@pytest.mark.notebook
def test_comparison_tables_match_results():
    page = COMPARISON_PAGE.read_text(encoding="utf-8")
    tables = sorted((ROOT / "results" / "compare").glob("*/compare.md"))
    assert tables, "no results/compare/<task>/compare.md"
    for table in tables:
        for line in table.read_text(encoding="utf-8").splitlines():
            if line.startswith("|") or line.startswith("Significant"):
                assert line in page, f"{COMPARISON_PAGE.relative_to(ROOT)} differs from " \
                                     f"{table.relative_to(ROOT)}: missing {line!r}"


# The README's headline tables: each column is copied from one column of the quoted outputs (the first of these
# that the source row has). ``filter: `` marks the columns behind the safety filter in the sources too.
HEADLINE_COLUMNS = {
    "mean mm": ("alone: mean (arm_0 / arm_1) mm", "pos_error_mm_mean"),
    "≤ 10 mm": ("≤ 10 mm", "success_rate_10mm"),
    "collisions": ("collisions", "collision_rate"),
    "self-collisions": ("self-collisions", "self_collision_rate"),
    "episode success": ("episode success", "success_10mm_no_collision_rate"),
    "RMS mm": ("alone: tracking RMS (arm_0 / arm_1) mm",),
    "max mm": ("max mm",),
    "orientation RMS deg": ("orientation RMS deg",),
    "filter: mean mm": ("filter: mean (arm_0 / arm_1) mm", "filter: pos_error_mm_mean"),
    "filter: collisions": ("filter: collisions", "filter: collision_rate"),
    "filter: episode success": ("filter: episode success", "filter: success_10mm_no_collision_rate"),
    "filter: steps changed": ("filter: steps changed", "filter: safety_filter_interventions"),
    "J / episode": ("J / episode",),
    "effort N²m²s": ("effort N²m²s",),
    "peak torque / limit": ("peak torque / limit",),
    "steps to rest": ("steps to rest",),
    "obstacle contacts": ("obstacle contacts",),
    "any contact": ("any contact",),
    "min obstacle clearance mm": ("min obstacle clearance mm",),
    "filter: any contact": ("filter: any contact",),
}


def cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def source_rows(lines: list[str], filtered: bool = False) -> dict[str, dict[str, str]]:
    """The rows of one markdown table of a helper's output, by their first cell: column name -> cell. The columns
    from the first ``filter:`` one on are named ``filter: <name>`` (all of them with ``filtered``)."""
    table = [line for line in lines if line.startswith("|") and not line.startswith("|---")]
    if not table:
        return {}
    names, behind = [], filtered
    for i, name in enumerate(cells(table[0])):
        behind = behind or name.startswith("filter:")
        names.append(f"filter: {name}" if behind and i and not name.startswith("filter:") else name)
    return {row[0]: dict(zip(names, row)) for row in map(cells, table[1:])}


def comparison_rows(task: str) -> dict[str, dict[str, str]]:
    """``results/compare/<task>/compare.md``'s two tables (alone, then behind the filter), by trainer."""
    rows: dict[str, dict[str, str]] = {}
    text = (ROOT / "results" / "compare" / task / "compare.md").read_text(encoding="utf-8")
    for part, block in enumerate(re.findall(r"(?:^\|.*\n)+", text, flags=re.M)):
        for trainer, row in source_rows(block.splitlines(), filtered=part > 0).items():
            rows.setdefault(trainer, {}).update(row)
    return rows


def commands(block: str) -> list[list[str]]:
    """The commands of the fenced code blocks of ``block``: continuation lines joined, comments dropped."""
    found = []
    for code in re.findall(r"```\w*\n(.*?)```", block, flags=re.S):
        for line in re.sub(r"\\\n\s*", " ", code).splitlines():
            line = re.sub(r"(^|\s)#.*$", "", line).strip()
            if line:
                found.append(shlex.split(line))
    return found


HELPERS = {"summarize_runs": summarize_runs.main, "check_targets": check_targets.main}


def sources(block: str) -> dict[str, dict[str, str]]:
    """The rows that the commands quoted in ``block`` write, by their first cell."""
    rows: dict[str, dict[str, str]] = {}
    for argv in commands(block):
        script = None
        if argv[:2] == ["python", "-m"] and argv[2].startswith("analysis."):
            script, args = argv[2].removeprefix("analysis."), argv[3:]
        elif argv[:1] == ["python"] and re.fullmatch(r"scripts/\w+\.py", argv[1]):
            script, args = Path(argv[1]).stem, argv[2:]
        if script in HELPERS:
            rows.update(source_rows(output(HELPERS[script], args).splitlines()))
        elif script == "compare":
            rows.update(comparison_rows(args[args.index("--task") + 1] if "--task" in args else "reach"))
    return rows


def readme_tables() -> list[tuple[str, list[str]]]:
    """``(the text before it back to the previous heading or table, its lines)`` of every table of README.md."""
    found, block, table, fence = [], [], [], False
    for line in README.read_text(encoding="utf-8").splitlines():
        fence = fence != line.startswith("```")
        if not fence and line.startswith("|"):
            table.append(line)
            continue
        if table:
            found.append(("\n".join(block), table))
            block, table = [], []
        if not fence and line.startswith("#"):
            block = []
        block.append(line)
    if table:
        found.append(("\n".join(block), table))
    return found


def test_readme_tables_are_found():
    tables = readme_tables()
    assert [cells(table[0])[0] for _, table in tables] == ["reach", "drives", "obstacles", "cross", "track"], \
        "one headline table per task, the reach task's drive costs and its obstacle scenarios"
    assert all(commands(block) for block, _ in tables), "each headline table quotes its commands above it"


@pytest.mark.notebook
def test_readme_headline_tables_are_copied_from_the_quoted_outputs():
    for block, table in readme_tables():
        task, *header = cells(table[0])
        unknown = [name for name in header if name not in HEADLINE_COLUMNS]
        assert not unknown, f"README {task} table: no source column for {unknown}"
        rows = sources(block)
        assert rows, f"README {task} table: the text above it quotes no command whose output it could copy"
        for line in table[2:]:
            first, *values = cells(line)
            key = re.search(r"`([^`]+)`", first)
            assert key and key.group(1) in rows, f"README {task} table: {first!r} is in no quoted output"
            source = rows[key.group(1)]
            for name, value in zip(header, values):
                expected = next((source[c] for c in HEADLINE_COLUMNS[name] if c in source), None)
                assert value == expected, f"README {task} table, {first} / {name}: {value!r}, the source: {expected!r}"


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
    cells_ = summarize_runs.cross_row("r", metrics).split(" | ")
    assert len(cells_) == summarize_runs.CROSS_HEADER.count(" | ") + 1
    assert cells_[7] == "87.5 %" and cells_[11] == "" and cells_[12] == "0.10 % |"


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
