"""Tests of the paper's differentiable-FK trainer (:mod:`trainers.fk_supervised`)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs.parallel_env import DualArmParallelEnv
from marl_arms.envs.simulator import Episode
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, end_effector_position
from trainers.fk_supervised import (
    FKSupervisedConfig,
    build_model,
    load_fk_policy,
    paper_loss_terms,
    save_model,
    train,
)
from trainers.fk_supervised_data import FKTargetGeometry, make_dataset, radius_cosine

ROOT = Path(__file__).resolve().parents[2]
TINY = {"train_size": 2000, "val_size": 500, "hidden_layers": 2, "hidden_units": 32, "batch_size": 100,
        "epochs": 4, "eval_batch_size": 500}


def _predicted_and_true(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Source angles (targets) and 'predicted' angles, some beyond the limits. Shapes: (n, 2, 7) each."""
    rng = np.random.default_rng(seed)
    lo, hi = JOINT_LOWER, JOINT_UPPER
    true_q = lo + (hi - lo) * rng.random((n, 2, 7))
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    pred_q = mid + 1.15 * half * (2.0 * rng.random((n, 2, 7)) - 1.0)
    return pred_q, true_q


def test_paper_loss_equals_metric_from_parallel_env() -> None:
    env_config = EnvConfig()
    config = FKSupervisedConfig.from_dict({"variant": "faithful"})
    geometry = FKTargetGeometry(env_config, dtype=torch.float64)
    pred_q, true_q = _predicted_and_true(40, seed=0)
    targets = end_effector_position(torch.as_tensor(true_q), geometry.base_poses)
    geom = geometry.evaluate(torch.as_tensor(pred_q), targets)
    loss = paper_loss_terms(geom, config).numpy()
    env = DualArmParallelEnv(env_config)
    expected, fined = [], []
    for k in range(len(pred_q)):
        episode = Episode(q0=pred_q[k], target_q=np.repeat(true_q[k][None], env_config.max_steps + 1, axis=0))
        _, infos = env.reset(options={"episode": episode})
        arms = [infos[a] for a in env.possible_agents]
        outside = bool(((pred_q[k] < JOINT_LOWER) | (pred_q[k] > JOINT_UPPER)).any())
        bad = outside or any(i["collision"] or i["self_collision"] for i in arms)
        expected.append(1e5 * sum(i["pos_error"] for i in arms) + 1000.0 * bad)
        fined.append(bad)
        cos = radius_cosine(torch.as_tensor(np.stack([i["ee_pos"] for i in arms]))[None],
                            torch.as_tensor(np.stack([i["target_pos"] for i in arms]))[None], geometry.origins)
        torch.testing.assert_close(geom.accuracy[k], cos[0])
    assert 0 < sum(fined) < len(fined)  # both kinds of sample are exercised
    np.testing.assert_allclose(loss, expected, rtol=0, atol=1e-4)


def test_constant_fine_has_zero_gradient() -> None:
    config = FKSupervisedConfig.from_dict({})
    geometry = FKTargetGeometry(EnvConfig(), dtype=torch.float64)
    pred_q, true_q = _predicted_and_true(16, seed=1)
    targets = end_effector_position(torch.as_tensor(true_q), geometry.base_poses)
    q = torch.as_tensor(pred_q).requires_grad_(True)
    geom = geometry.evaluate(q, targets)
    assert geom.invalid.any()
    (with_fine,) = torch.autograd.grad(paper_loss_terms(geom, config).mean(), q, retain_graph=True)
    (without,) = torch.autograd.grad(1e5 * geom.distance.sum(-1).mean(), q)
    torch.testing.assert_close(with_fine, without)


def test_dataset_is_step_two() -> None:
    geometry = FKTargetGeometry(EnvConfig(), dtype=torch.float64)
    data = make_dataset(300, geometry, seed=3, chunk=128)
    assert data.targets.shape == (300, 2, 3) and data.q.shape == (300, 2, 7)
    assert bool(((data.q >= geometry.lower) & (data.q <= geometry.upper)).all())
    torch.testing.assert_close(end_effector_position(data.q, geometry.base_poses), data.targets)
    free = make_dataset(200, geometry, seed=3, filter_collisions=True, chunk=128)
    geom = geometry.evaluate(free.q, free.targets)
    assert not geom.collides.any() and geom.distance.max() < 1e-12


@pytest.mark.parametrize("variant", ["faithful", "improved"])
def test_tiny_training_lowers_the_loss(variant: str) -> None:
    config = FKSupervisedConfig.from_dict({**TINY, "variant": variant})
    history = train(config).history
    assert len(history) == TINY["epochs"]
    assert history[-1]["train_loss"] < 0.95 * history[0]["train_loss"]
    assert history[-1]["val_pos_err_mean_mm"] < history[0]["val_pos_err_mean_mm"]
    for key in ("val_accuracy", "val_invalid_share", "val_pos_err_p95_mm", "val_exec_pos_err_mean_mm"):
        assert np.isfinite(history[-1][key])
    if variant == "improved":
        assert all(h["train_limit_share"] == 0.0 and h["val_limit_share"] == 0.0 for h in history)


def test_saved_model_loads_as_policy(tmp_path: Path) -> None:
    config = FKSupervisedConfig.from_dict({**TINY, "variant": "faithful"})
    model = build_model(config)
    save_model(tmp_path / "model.pt", model, config)
    blob = torch.load(tmp_path / "model.pt", weights_only=True)
    assert set(blob) == {"format", "state_dict", "config"}
    policy = load_fk_policy(tmp_path / "model.pt", clip=False)
    targets = np.random.default_rng(0).normal(0.0, 0.3, (5, 2, 3))
    q = policy(targets)
    assert q.shape == (5, 2, 7) and q.dtype == np.float64
    expected = model(torch.as_tensor(targets, dtype=torch.float32)).detach().numpy()
    np.testing.assert_allclose(q, expected, atol=1e-6)
    clipped = load_fk_policy(tmp_path / "model.pt")(torch.as_tensor(targets[0]))
    assert clipped.shape == (2, 7)
    assert bool(((clipped >= torch.as_tensor(JOINT_LOWER)) & (clipped <= torch.as_tensor(JOINT_UPPER))).all())


@pytest.mark.parametrize(("values", "needle"), [
    ({"batchsize": 10}, "batchsize"),
    ({"epochs": 2.5}, "epochs"),
    ({"epochs": True}, "epochs"),
    ({"learning_rate": "fast"}, "learning_rate"),
    ({"variant": "best"}, "variant"),
    ({"env": {"not_a_key": 1}}, "not_a_key"),
    ({"train_size": 0}, "train_size"),
])
def test_bad_config_errors_name_the_key(values: dict, needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        FKSupervisedConfig.from_dict(values)


def test_yaml_configs_load() -> None:
    import yaml

    for name in ("fk_supervised.yaml", "fk_supervised_paper.yaml"):
        FKSupervisedConfig.from_dict(yaml.safe_load((ROOT / "configs" / name).read_text()))
    paper = FKSupervisedConfig.from_dict(yaml.safe_load((ROOT / "configs" / "fk_supervised_paper.yaml").read_text()))
    assert (paper.train_size, paper.val_size, paper.hidden_layers, paper.hidden_units) == (1_000_000, 100_000, 6, 1024)
    assert (paper.batch_size, paper.epochs) == (1000, 25)


@pytest.mark.slow
def test_script_writes_run_dir(tmp_path: Path) -> None:
    sets = [f"--set={k}={v}" for k, v in {**TINY, "epochs": 2}.items()]
    cmd = [sys.executable, str(ROOT / "scripts" / "train_fk_supervised.py"), "--variant", "improved",
           "--run-dir", str(tmp_path / "run"), "--device", "cpu", *sets]
    subprocess.run(cmd, check=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": ""}, capture_output=True,
                   timeout=120)
    for name in ("config.yaml", "metrics.json", "metrics.csv", "loss.png", "accuracy.png", "model.pt"):
        assert (tmp_path / "run" / name).is_file(), name
    assert load_fk_policy(tmp_path / "run" / "model.pt").config.variant == "improved"
