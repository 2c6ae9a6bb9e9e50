"""ONNX export: onnxruntime matches torch to 1e-5, the exported file evaluates, bad files are refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from marl_arms.envs.parallel_env import DualArmParallelEnv
from marl_arms.envs.simulator import OBS_DIM, STATE_DIM
from tests.trainers.test_cli import make_run, run_cli
from trainers.export import onnx_controller, read_metadata
from trainers.policy import load_run, make_controller


@pytest.fixture(scope="module", params=["mappo", "joint"])
def exported(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fake run of each trainer exported with ``marl-arms export`` into its folder."""
    run = make_run(tmp_path_factory.mktemp(request.param) / "run", trainer=request.param)
    status, out, err = run_cli("export", str(run))
    assert status == 0, err
    assert "max |onnx - torch|" in out
    return run


def env_batch(episodes: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Observations (E, 2, 37) and states (E, 37) of freshly reset envs."""
    envs = [DualArmParallelEnv(max_steps=10) for _ in range(episodes)]
    for k, env in enumerate(envs):
        env.reset(seed=k)
    return np.stack([e.sim.observations() for e in envs]), np.stack([e.state() for e in envs])


def test_onnx_matches_torch(exported: Path) -> None:
    config, actor, _ = load_run(exported)
    torch_ctl, onnx_ctl = make_controller(actor, config.trainer), onnx_controller(exported / "policy.onnx",
                                                                               config.trainer)
    obs, state = env_batch()
    np.testing.assert_allclose(onnx_ctl(obs, state), torch_ctl(obs, state), atol=1e-5, rtol=0)
    rng = np.random.default_rng(1)
    obs, state = rng.normal(size=(33, 2, OBS_DIM)), rng.normal(size=(33, STATE_DIM))  # another batch size: dynamic axis
    np.testing.assert_allclose(onnx_ctl(obs, state), torch_ctl(obs, state), atol=1e-5, rtol=0)


def test_metadata_names_trainer(exported: Path) -> None:
    trainer, config = read_metadata(exported / "policy.onnx")
    assert trainer == load_run(exported)[0].trainer == config.trainer


def test_eval_onnx_equals_eval_torch(exported: Path, tmp_path: Path) -> None:
    a, b = tmp_path / "onnx.json", tmp_path / "torch.json"
    assert run_cli("eval", str(exported), "--onnx", str(exported / "policy.onnx"), "--episodes", "2",
                   "--json", str(a))[0] == 0
    assert run_cli("eval", str(exported), "--episodes", "2", "--json", str(b))[0] == 0
    ma, mb = json.loads(a.read_text()), json.loads(b.read_text())
    assert ma["pos_error_mm_mean"] == pytest.approx(mb["pos_error_mm_mean"], abs=1e-3)


def test_truncated_onnx_exits_2(exported: Path, tmp_path: Path) -> None:
    bad = tmp_path / "policy.onnx"
    blob = (exported / "policy.onnx").read_bytes()
    bad.write_bytes(blob[: len(blob) // 3])
    status, _, err = run_cli("eval", "--onnx", str(bad), "--episodes", "1")
    assert status == 2 and str(bad) in err


def test_onnx_of_another_trainer_than_run_exits_2(exported: Path, tmp_path: Path) -> None:
    other = make_run(tmp_path / "other", trainer="ippo")
    status, _, err = run_cli("eval", str(other), "--onnx", str(exported / "policy.onnx"), "--episodes", "1")
    assert status == 2 and "ippo" in err
