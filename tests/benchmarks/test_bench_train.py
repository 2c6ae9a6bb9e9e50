"""``benchmarks/bench_train.py``: side-by-side processes (``--processes``), their figures and the table, the precision
the main job would run."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import trainers.train
from benchmarks import bench_train

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = [sys.executable, "-m", "benchmarks.bench_train"]

TINY = ["--set", "num_envs=8", "--set", "compile_env=false", "--set", "runner.torch_compile_mode=null",
        "--variant", "tiny=runner.algorithm.use_mixed_precision=false"]


def test_side_by_side_throughput_adds_up_and_the_rest_is_per_process() -> None:
    figures = [{"seconds_per_iteration": 2.0, "collect_s": 0.5, "learn_s": 1.5},
               {"seconds_per_iteration": 4.0, "collect_s": 1.0, "learn_s": 3.0},
               {"seconds_per_iteration": 3.0, "collect_s": 0.7, "learn_s": 2.3}]
    combined = bench_train.combine(figures, per_iteration=120)
    assert combined["total"] == pytest.approx(60.0 + 30.0 + 40.0)
    assert (combined["seconds_per_iteration"], combined["collect_s"], combined["learn_s"]) == (3.0, 0.7, 2.3)


def test_the_table_has_a_processes_column_only_when_some_row_ran_side_by_side() -> None:
    row = {"variant": "v", "threads": 1, "learn_env_steps_per_s": 1000.0, "seconds_per_iteration": 2.0,
           "collect_s": 0.5, "learn_s": 1.5, "iterations_13_min": 390.0, "speedup": 1.0}
    alone = bench_train.markdown([row]).splitlines()
    assert "processes" not in alone[0] and alone[2] == "| v | 1 | 1,000 | 2.000 (0.500 + 1.500) | 390 | 1.00x |"
    both = bench_train.markdown([{**row, "processes": 1}, {**row, "processes": 2}]).splitlines()
    assert "| processes |" in both[0] and both[3].startswith("| v | 1 | 2 | 1,000 |")


@pytest.mark.slow
def test_two_processes_run_side_by_side_and_report_their_sum() -> None:
    cmd = [*SCRIPT, "--iterations", "1", "--warmup", "0", "--repeats", "1", "--threads", "1",
           "--processes", "2", "--json", *TINY]
    out = subprocess.run(cmd, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True,
                         check=True, timeout=300)
    (row,) = json.loads(out.stdout)["variants"]
    assert row["processes"] == 2 and row["threads"] == 1
    assert row["seconds_per_iteration"] > 0 and row["learn_env_steps_per_s"] > 0 and row["precision"] == "fp32"


@pytest.mark.parametrize("bad", [["--processes", "0"], ["--threads", "0"]])
def test_bad_counts_are_clear_errors(bad: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        bench_train.main(bad)
    assert "must be >= 1, got 0" in capsys.readouterr().err



@pytest.mark.slow
def test_a_failing_side_by_side_process_is_an_error_not_a_hang() -> None:
    """No CUDA device on the test machines: building the runner fails inside the workers, before the barrier."""
    cmd = [*SCRIPT, "--iterations", "1", "--warmup", "0", "--repeats", "1", "--threads", "1",
           "--processes", "2", "--json", *TINY, "--set", "device=cuda:7"]
    out = subprocess.run(cmd, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode != 0 and "side-by-side benchmark process failed" in out.stderr


@pytest.mark.parametrize("native, sets, expected", [(False, [], "fp32"), (True, [], "bf16"),
                                                     (False, ["bf16_fallback=false"], "bf16")])
def test_a_bf16_variant_runs_the_precision_of_the_main_job(native: bool, sets: list[str], expected: str,
                                                           monkeypatch: pytest.MonkeyPatch,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    """Without native bf16 the trainer's fallback (``trainers.train.resolve_precision``) runs the update in fp32, and so
    does the benchmark, unless ``bf16_fallback=false``; nothing is printed (``--json`` stays one object)."""
    monkeypatch.setattr(trainers.train, "native_bf16", lambda device: native)
    args = argparse.Namespace(trainer="mappo", task="reach", overrides=sets)
    config = bench_train.resolved_config(["runner.algorithm.use_mixed_precision=true"], args)
    assert bench_train.precision(config) == expected
    assert config.runner["algorithm"]["use_mixed_precision"] == (expected == "bf16")
    assert bench_train.precision(bench_train.resolved_config(["runner.algorithm.use_mixed_precision=false"], args)) \
        == "fp32"
    assert capsys.readouterr().out == ""


def test_the_table_names_the_precision_only_where_the_rows_do() -> None:
    row = {"variant": "v", "threads": 1, "learn_env_steps_per_s": 1000.0, "seconds_per_iteration": 2.0,
           "collect_s": 0.5, "learn_s": 1.5, "iterations_13_min": 390.0, "speedup": 1.0, "precision": "fp32"}
    lines = bench_train.markdown([row]).splitlines()
    assert "| update |" in lines[0] and lines[2] == "| v | 1 | fp32 | 1,000 | 2.000 (0.500 + 1.500) | 390 | 1.00x |"
