"""The README's run tables are what ``scripts/summarize_runs.py`` and ``scripts/error_tails.py --markdown`` write from
``results/``."""

from __future__ import annotations

import contextlib
import io
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import error_tails  # noqa: E402
import summarize_runs  # noqa: E402


def test_readme_run_tables_match_results():
    readme = (ROOT / "README.md").read_text()
    commands = re.findall(r"`python scripts/summarize_runs.py ((?:--track )?(?:results/run_records/\S+\s*)+)`", readme)
    assert commands, "the README quotes no summarize_runs command"
    for command in commands:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            summarize_runs.main([p if p.startswith("--") else str(ROOT / p) for p in command.split()])
        for line in out.getvalue().splitlines():
            assert line in readme, f"README differs from `summarize_runs.py {command}`: missing {line!r}"


def test_readme_error_tail_tables_match_results():
    readme = (ROOT / "README.md").read_text()
    commands = re.findall(r"`python scripts/error_tails.py --markdown (results/\S+) (results/\S+)`", readme)
    assert commands, "the README quotes no error_tails --markdown command"
    for alone, behind in commands:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            error_tails.main(["--markdown", str(ROOT / alone), str(ROOT / behind)])
        for line in out.getvalue().splitlines():
            assert line in readme, f"README differs from `error_tails.py --markdown {alone} {behind}`: {line!r}"


def test_readme_comparison_tables_match_results():
    readme = (ROOT / "README.md").read_text()
    tables = sorted((ROOT / "results" / "compare").glob("*/compare.md"))
    assert tables, "no results/compare/<task>/compare.md"
    for table in tables:
        for line in table.read_text().splitlines():
            if line.startswith("|") or line.startswith("Significant"):
                assert line in readme, f"README differs from {table.relative_to(ROOT)}: missing {line!r}"
