"""Smoke runs of the trainers through the main script (CleanRL style), resume, crash safety, multi-GPU guard."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from trainers.config import TrainConfig, apply_overrides
from trainers.presets import default_config
from trainers.runner import SafeOnPolicyRunner, latest_checkpoint, safe_load_checkpoint
from trainers.train import build_runner, native_bf16, resolve_precision, train

ROOT = Path(__file__).resolve().parents[2]
COMPILED_TINY = ["--num-envs", "16", "--set", "runner.num_steps_per_env=8",
                 "--set", "runner.actor.hidden_dims=[32, 32]", "--set", "runner.critic.hidden_dims=[32, 32]",
                 "--set", "env.max_steps=20", "--set", "eval_episodes=4"]
TINY = [*COMPILED_TINY, "--set", "compile_env=false", "--set", "runner.torch_compile_mode=null"]
"""A tiny run, nothing compiled (compiling takes longer than the run); the main job's smoke run keeps the compile."""


def run_script(*args: str, env: dict | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if k != "WORLD_SIZE"}
    environ.update(PYTHONPATH=str(ROOT), **(env or {}))
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "train_marl.py"), *args], capture_output=True,
                          text=True, env=environ, timeout=timeout, cwd=ROOT)


@pytest.mark.slow
@pytest.mark.parametrize("trainer", ["mappo", "ippo", "joint", "mappo_shield"])
def test_trainer_smoke_run(trainer, tmp_path):
    tiny = COMPILED_TINY if trainer == "mappo_shield" else TINY  # the main job's trainer, as it runs: compiled
    result = run_script("--trainer", trainer, "--iterations", "2", "--run-dir", str(tmp_path), *tiny)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "[marl_arms] it 2/2" in result.stdout and "env-steps/s" in result.stdout
    assert (tmp_path / "config.yaml").is_file() and latest_checkpoint(tmp_path) is not None
    metrics = json.loads((tmp_path / "eval.json").read_text())
    assert metrics["trainer"] == trainer and metrics["episodes"] == 4
    filtered = metrics["with_safety_filter"]
    assert filtered["episodes"] == 4 and "safety_filter_interventions" in filtered
    assert list(tmp_path.glob("events.out.tfevents*")), "TensorBoard logs missing"


def test_the_main_job_is_mappo_with_shield_distillation():
    from scripts import train_marl as script
    config = script.resolve_config(script.parse_args([]))
    assert config.trainer == "mappo_shield" and config.safety_filter.in_loop
    assert config.runner["algorithm"]["class_name"] == "trainers.ppo_shield:PPOShieldDistillation"


@pytest.mark.slow
def test_track_task_trains(tmp_path):
    result = run_script("--task", "track", "--iterations", "1", "--run-dir", str(tmp_path), *TINY)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "tracking_rms_mm" in json.loads((tmp_path / "eval.json").read_text())


@pytest.mark.slow
def test_bad_flags_give_clear_errors(tmp_path):
    result = run_script("--set", "runner.algorithm.learning_rat=0.1", "--run-dir", str(tmp_path))
    assert result.returncode == 2 and "learning_rat" in result.stderr
    result = run_script("--resume", str(tmp_path / "nothing"))
    assert result.returncode != 0 and "nothing" in result.stderr


@pytest.mark.slow
def test_world_size_on_cpu_is_refused(tmp_path):
    result = run_script("--iterations", "1", "--run-dir", str(tmp_path), *TINY, env={"WORLD_SIZE": "2"})
    assert result.returncode == 2 and "WORLD_SIZE=2" in result.stderr and "cuda" in result.stderr


@pytest.mark.slow
def test_resume_restores_iteration_optimizer_and_normaliser(tmp_path):
    first = run_script("--iterations", "2", "--run-dir", str(tmp_path), "--no-eval", *TINY,
                       "--set", "runner.save_interval=1")
    assert first.returncode == 0, first.stderr[-3000:]
    before = safe_load_checkpoint(latest_checkpoint(tmp_path))
    resumed = run_script("--resume", str(tmp_path), "--iterations", "4", "--no-eval")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert f"resuming {tmp_path}" in resumed.stdout
    after = safe_load_checkpoint(latest_checkpoint(tmp_path))
    assert after["iter"] > before["iter"]
    assert after["optimizer_state_dict"]["state"], "optimizer state lost"
    key = next(k for k in before["actor_state_dict"] if "normalizer" in k and "mean" in k)
    assert not torch.equal(before["actor_state_dict"][key], after["actor_state_dict"][key])  # kept learning
    assert "iterations: 4" in (tmp_path / "config.yaml").read_text()


@pytest.mark.slow
def test_a_resumed_run_staggers_its_episodes(tmp_path, monkeypatch):
    """The envs' episodes are not checkpointed, so a resumed run starts new ones: with random lengths, as a new run
    does, not all in step (they would then all end in the same iteration)."""
    first = run_script("--iterations", "1", "--run-dir", str(tmp_path), "--no-eval", *TINY)
    assert first.returncode == 0, first.stderr[-3000:]
    calls = []
    monkeypatch.setattr(SafeOnPolicyRunner, "learn", lambda self, n, init_at_random_ep_len=False: calls.append(
        init_at_random_ep_len))
    config = TrainConfig.from_dict({**TrainConfig.from_yaml(str(tmp_path / "config.yaml")).to_dict(), "iterations": 3})
    train(config, tmp_path, resume=True, evaluate_after=False)
    assert calls == [True]


@pytest.mark.slow
def test_sigkill_loses_only_steps_since_last_checkpoint(tmp_path):
    args = [sys.executable, str(ROOT / "scripts" / "train_marl.py"), "--iterations", "500", "--run-dir",
            str(tmp_path), "--no-eval", *TINY, "--set", "runner.save_interval=2"]
    environ = {k: v for k, v in os.environ.items() if k != "WORLD_SIZE"}
    proc = subprocess.Popen(args, cwd=ROOT, env={**environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while time.time() < deadline:
        ckpt = latest_checkpoint(tmp_path)
        if ckpt is not None and int(ckpt.stem.split("_")[1]) >= 4:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    for checkpoint in tmp_path.glob("model_*.pt"):
        safe_load_checkpoint(checkpoint)  # every visible checkpoint is complete
    last = safe_load_checkpoint(latest_checkpoint(tmp_path))["iter"]
    resumed = run_script("--resume", str(tmp_path), "--iterations", str(last + 3), "--no-eval")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert f"iteration {last + 1} of {last + 3}" in resumed.stdout


def test_close_start_curriculum_reaches_the_training_env():
    values = apply_overrides(default_config(), ["num_envs=8", "close_start_share=0.5", "close_start_clearance=0.08"])
    env = build_runner(TrainConfig.from_dict(values), None, "cpu", 0).env.env
    assert (env.close_start_share, env.close_start_clearance) == (0.5, 0.08)
    assert default_config(task="track")["reset"]["close_start_share"] == 0.0  # the track task starts on its trajectory


def test_safety_filter_reaches_the_training_env():
    values = apply_overrides(default_config(), ["num_envs=8", "train_safety_filter=true", "safety_filter_margin=0.005",
                                                "safety_filter_weight=-1.5"])
    env = build_runner(TrainConfig.from_dict(values), None, "cpu", 0).env.env
    assert (env.safety_filter_margin, env.safety_filter_weight) == (0.005, -1.5)


def test_bf16_falls_back_to_fp32_only_where_the_device_lacks_native_bf16(capsys):
    config = TrainConfig.from_dict(default_config())
    assert config.runner["algorithm"]["use_mixed_precision"] and config.bf16_fallback
    emulated = resolve_precision(config, "cpu", native=False)
    assert emulated.runner["algorithm"]["use_mixed_precision"] is False
    assert "no native bf16" in capsys.readouterr().out
    assert config.runner["algorithm"]["use_mixed_precision"] is True  # the input is left unchanged
    assert emulated.to_dict() == {**config.to_dict(), "runner": emulated.runner}
    assert resolve_precision(config, "cpu", native=True) is config
    kept = TrainConfig.from_dict(apply_overrides(default_config(), ["bf16_fallback=false"]))
    assert resolve_precision(kept, "cpu", native=False) is kept
    assert isinstance(native_bf16("cpu"), bool)


@pytest.mark.slow
def test_the_run_config_records_the_precision_that_ran(tmp_path):
    result = run_script("--iterations", "1", "--run-dir", str(tmp_path), "--no-eval", *TINY)
    assert result.returncode == 0, result.stderr[-3000:]
    ran = TrainConfig.from_yaml(str(tmp_path / "config.yaml")).runner["algorithm"]["use_mixed_precision"]
    assert ran is native_bf16("cpu")
    assert ("no native bf16" in result.stdout) is (not ran)
