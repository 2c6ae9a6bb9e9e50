"""``benchmarks/bench_reset.py``: the reset timing of close starts (figures are not checked, their meaning is)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks import bench_reset

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = [sys.executable, "-m", "benchmarks.bench_reset"]


def test_closer_starts_take_more_sampling_rounds() -> None:
    """Starts within 10 mm of D need more rejection-sampling rounds than starts within 80 mm (same seed)."""
    loose = bench_reset.time_resets(envs=32, share=0.5, clearance=0.1, repeats=1)
    close = bench_reset.time_resets(envs=32, share=0.5, clearance=0.03, repeats=1)
    assert loose["reset_ms"] > 0 and close["reset_ms"] > 0
    assert 1 <= loose["geometry_calls"] < close["geometry_calls"]


@pytest.mark.slow
def test_cli_prints_one_row_per_clearance_and_refuses_bad_counts() -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [*SCRIPT, "--envs", "8", "--repeats", "1", "--threads", "1", "--clearance", "0.1", "0.05", "--json"]
    rows = json.loads(subprocess.run(cmd, env=env, capture_output=True, text=True, check=True, timeout=120).stdout)
    assert [r["clearance_m"] for r in rows] == [0.1, 0.05]
    bad = subprocess.run([*SCRIPT, "--envs", "0"], env=env, capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "got 0" in bad.stderr
