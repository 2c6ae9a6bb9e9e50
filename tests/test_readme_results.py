"""The README's run tables are what ``scripts/summarize_runs.py`` writes from ``results/run_records``."""

from __future__ import annotations

import contextlib
import io
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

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
