"""``marl-arms eval`` / ``export``: the happy path, and bad inputs refused with exit status 2 and a clear message.

Runs are faked (an untrained actor and critic saved in rsl-rl's checkpoint format beside a resolved config.yaml)
so the tests need no training; episodes are short (10 steps).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

from trainers.cli import main
from trainers.config import TrainConfig
from trainers.policy import build_actor
from trainers.presets import default_config
from trainers.registry import critic_inputs

ROOT = Path(__file__).resolve().parents[2]


def small_config(trainer: str, max_steps: int = 10) -> TrainConfig:
    """A default config of ``trainer`` with short episodes and a tiny budget."""
    values = default_config(trainer, "reach")
    values.update(num_envs=4, iterations=1, eval_episodes=2)
    values["env"]["max_steps"] = max_steps
    return TrainConfig.from_dict(values)


def build_critic(config: TrainConfig) -> torch.nn.Module:
    """An untrained critic of ``config``'s trainer."""
    critic_class, critic_cfg = resolve_class(dict(config.runner["critic"]))
    dummy = TensorDict({"critic": torch.zeros(1, critic_inputs(config.env_config())[config.trainer])}, batch_size=[1])
    return critic_class(dummy, {"critic": ["critic"]}, "critic", 1, **critic_cfg)


def make_run(run_dir: Path, trainer: str = "mappo", config_trainer: str | None = None) -> Path:
    """Writes a fake run: ``config.yaml`` of ``config_trainer`` (default ``trainer``) and a ``trainer`` checkpoint."""
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(0)
    config = small_config(trainer)
    actor = build_actor(config)
    with torch.no_grad():
        for p in actor.parameters():
            p.add_(0.05 * torch.randn_like(p))
    data = {"actor_state_dict": actor.state_dict(), "critic_state_dict": build_critic(config).state_dict(),
            "optimizer_state_dict": {}, "iter": 0, "infos": None}
    torch.save(data, run_dir / "model_0.pt")
    written = small_config(config_trainer or trainer).to_dict()
    (run_dir / "config.yaml").write_text(yaml.safe_dump(written, sort_keys=False))
    return run_dir


class CodeRunner:
    """Unpickling this calls ``os.system("touch <marker>")``: what a malicious checkpoint would do."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        import os

        return os.system, (f"touch {self.marker}",)


def run_cli(*args: str) -> tuple[int, str, str]:
    """``main(args)`` with captured output: ``(status, stdout, stderr)``."""
    import contextlib
    import io

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(list(args))
    return status, out.getvalue(), err.getvalue()


def test_eval_run_prints_table_and_writes_json(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run")
    status, out, _ = run_cli("eval", str(run), "--episodes", "3", "--json", str(tmp_path / "m.json"))
    assert status == 0
    assert "final error mean (mm)" in out and "collision rate" in out
    metrics = json.loads((tmp_path / "m.json").read_text())
    for key in ("episodes", "task", "pos_error_mm_mean", "pos_error_mm_p95", "success_rate_5mm", "collision_rate",
                "min_clearance_m", "paper_accuracy", "per_arm"):
        assert key in metrics
    assert metrics["episodes"] == 3 and metrics["task"] == "reach"
    assert set(metrics["per_arm"]) == {"arm_0", "arm_1"}


def test_eval_is_deterministic_and_task_override(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run", trainer="joint")
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert run_cli("eval", str(run / "model_0.pt"), "--episodes", "2", "--task", "track", "--json", str(a))[0] == 0
    assert run_cli("eval", str(run), "--episodes", "2", "--task", "track", "--json", str(b))[0] == 0
    ma, mb = json.loads(a.read_text()), json.loads(b.read_text())
    assert ma["task"] == "track" and "tracking_rms_mm" in ma
    assert ma["pos_error_mm_mean"] == mb["pos_error_mm_mean"]


def test_missing_path_exits_2(tmp_path: Path) -> None:
    status, _, err = run_cli("eval", str(tmp_path / "nowhere"))
    assert status == 2 and "nowhere" in err


def test_pickled_code_is_refused_and_not_run(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run")
    marker = tmp_path / "pwned"
    torch.save({"actor_state_dict": CodeRunner(marker)}, run / "model_5.pt")
    status, _, err = run_cli("eval", str(run), "--episodes", "1")
    assert status == 2 and "model_5.pt" in err
    assert not marker.exists()


def test_truncated_checkpoint_exits_2(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run")
    blob = (run / "model_0.pt").read_bytes()
    (run / "model_0.pt").write_bytes(blob[: len(blob) // 2])
    status, _, err = run_cli("eval", str(run / "model_0.pt"), "--episodes", "1")
    assert status == 2 and "model_0.pt" in err


@pytest.mark.parametrize(("trainer", "config_trainer"), [("joint", "mappo"), ("mappo", "ippo"), ("ippo", "mappo")])
def test_checkpoint_of_another_trainer_exits_2(tmp_path: Path, trainer: str, config_trainer: str) -> None:
    run = make_run(tmp_path / "run", trainer=trainer, config_trainer=config_trainer)
    status, _, err = run_cli("eval", str(run), "--episodes", "1")
    assert status == 2 and "model_0.pt" in err and config_trainer in err


def test_bad_values_exit_2(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run")
    status, _, err = run_cli("eval", str(run), "--episodes", "0")
    assert status == 2 and "--episodes" in err
    with pytest.raises(SystemExit) as exc:
        run_cli("eval", str(run), "--task", "juggle")
    assert exc.value.code == 2
    status, _, err = run_cli("eval")
    assert status == 2 and "RUN_DIR" in err


def test_ik_reference_reaches_targets() -> None:
    status, out, _ = run_cli("eval", "--kind", "ik", "--episodes", "2")
    assert status == 0 and "final error mean" in out


def test_obstacles_flag_puts_a_scenario_under_a_reference(tmp_path: Path) -> None:
    out_json = tmp_path / "ik.json"
    status, out, _ = run_cli("eval", "--kind", "ik", "--episodes", "3", "--max-steps", "20", "--obstacles",
                             str(ROOT / "configs" / "obstacles" / "static.yaml"), "--json", str(out_json))
    metrics = json.loads(out_json.read_text())
    assert status == 0 and "obstacle collision rate" in out
    assert {"obstacle_collision_rate", "min_obstacle_clearance_m", "any_contact_rate"} <= set(metrics)
    assert metrics["any_contact_rate"] >= metrics["obstacle_collision_rate"]
    empty = tmp_path / "empty.yaml"
    empty.write_text("env: {task: reach}\n")
    status, _, err = run_cli("eval", "--kind", "ik", "--episodes", "2", "--obstacles", str(empty))
    assert status == 2 and "no obstacle scenario (env.obstacles) in the file" in err


def test_safety_filter_flag_removes_the_ik_references_collisions(tmp_path: Path) -> None:
    plain, filtered = tmp_path / "plain.json", tmp_path / "filtered.json"
    assert run_cli("eval", "--kind", "ik_plain", "--episodes", "40", "--json", str(plain))[0] == 0
    status, out, _ = run_cli("eval", "--kind", "ik_plain", "--episodes", "40", "--safety-filter", "--json",
                             str(filtered))
    assert status == 0 and "behind the safety filter" in out and "safety filter: steps changed" in out
    before, after = json.loads(plain.read_text()), json.loads(filtered.read_text())
    assert before["collision_rate"] > 0.0  # the plain IK ignores the other arm
    assert after["collision_rate"] == 0.0 and after["safety_filter_interventions"] > 0.0
    status, _, err = run_cli("eval", "--kind", "ik", "--episodes", "2", "--safety-filter", "--safety-margin", "-1")
    assert status == 2 and "margin must be a number in [0, 0.1] m, got -1.0" in err


def test_batched_flag_counts_contacts_with_their_bounds(tmp_path: Path) -> None:
    out_json = tmp_path / "batched.json"
    status, out, _ = run_cli("eval", "--kind", "ik_plain", "--episodes", "20", "--max-steps", "20", "--batched",
                             "--json", str(out_json))
    assert status == 0 and "20 episodes of the batched env" in out and "collision episodes: " in out
    metrics = json.loads(out_json.read_text())
    assert metrics["backend"] == "batched" and metrics["episodes"] == 20 and metrics["collision_episodes"] > 0
    assert metrics["collision_rate"] < metrics["collision_rate_upper"] < 1.0
    status, out, _ = run_cli("eval", "--kind", "ik_plain", "--episodes", "10", "--max-steps", "20", "--batched",
                             "--safety-filter")
    assert status == 0 and "collision episodes: 0 " in out and "safety filter: steps changed" in out
    status, _, err = run_cli("eval", "--kind", "ik", "--episodes", "0", "--batched")
    assert status == 2 and "--episodes must be >= 1, got 0" in err
    coal, batched = tmp_path / "coal.json", tmp_path / "referee.json"
    assert run_cli("eval", "--kind", "ik_plain", "--episodes", "6", "--max-steps", "20", "--json", str(coal))[0] == 0
    status, out, _ = run_cli("eval", "--kind", "ik_plain", "--episodes", "6", "--max-steps", "20", "--batched",
                             "--referee-episodes", "--json", str(batched))
    assert status == 0 and "the coal evaluation's episodes (seeds 10000..10005) on the batched env" in out
    coal, batched = json.loads(coal.read_text()), json.loads(batched.read_text())
    assert batched["pos_error_mm_mean"] == pytest.approx(coal["pos_error_mm_mean"], rel=1e-9)
    assert batched["collision_rate"] == coal["collision_rate"]
    status, _, err = run_cli("eval", "--kind", "ik", "--episodes", "2", "--referee-episodes")
    assert status == 2 and "add --batched" in err


def test_one_shot_delta_steps_respect_speed() -> None:
    from marl_arms.config import EnvConfig
    from marl_arms.control.controllers import actions_towards

    config = EnvConfig()
    q = np.zeros((1, 2, 7))
    a = actions_towards(q + 1.0, q, config)
    assert np.all(a == 1.0)
    small = actions_towards(q + 0.01, q, config)
    np.testing.assert_allclose(small, 0.01 / (config.max_joint_speed * config.dt))


@pytest.mark.slow
def test_python_dash_m_entry_point(tmp_path: Path) -> None:
    result = subprocess.run([sys.executable, "-m", "marl_arms", "eval", str(tmp_path / "missing.pt")],
                            cwd=ROOT, capture_output=True, text=True, timeout=120,
                            env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert result.returncode == 2 and "missing.pt" in result.stderr


def test_max_steps_sets_the_evaluation_horizon(tmp_path: Path) -> None:
    short, full = tmp_path / "short.json", tmp_path / "full.json"
    assert run_cli("eval", "--kind", "ik", "--episodes", "3", "--max-steps", "3", "--json", str(short))[0] == 0
    assert run_cli("eval", "--kind", "ik", "--episodes", "3", "--json", str(full))[0] == 0
    # 3 steps of at most 0.05 rad per joint do not get there; the env's own 100 do
    assert json.loads(short.read_text())["pos_error_mm_mean"] > 10 * json.loads(full.read_text())["pos_error_mm_mean"]
    status, _, err = run_cli("eval", "--kind", "ik", "--episodes", "1", "--max-steps", "0")
    assert status == 2 and "max_steps" in err and "0" in err
