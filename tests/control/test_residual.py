"""Residual control (``marl_arms.control.residual``): the composition, its vec-env adapter and a residual run end to
end."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.residual import base_controller, check_residual, combine, residual_controller
from marl_arms.control.tracker import resolved_rate_tracker
from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.envs.parallel_env import AGENTS, DualArmParallelEnv
from marl_arms.evaluation.episodes import evaluate
from trainers.config import TrainConfig
from trainers.loading import load_controller
from trainers.policy import load_run, make_controller
from trainers.presets import default_config
from trainers.rsl_rl_env import MultiAgentVecEnv, ResidualVecEnv, agent_rows_to_env, env_to_agent_rows
from trainers.train import build_runner, train

TRACK = EnvConfig(task="track", max_steps=20)


def zeros(obs: np.ndarray, state: np.ndarray) -> np.ndarray:
    return np.zeros((len(obs), 2, 7))


def test_a_zero_residual_is_the_base_controller() -> None:
    residual = residual_controller(resolved_rate_tracker(TRACK), zeros, 0.5)
    alone = evaluate(resolved_rate_tracker(TRACK), TRACK, episodes=6, seed=3)
    composed = evaluate(residual, TRACK, episodes=6, seed=3)
    assert composed["tracking_rms_mm"] == alone["tracking_rms_mm"] < 5.0


def test_the_residual_is_scaled_added_and_clipped() -> None:
    base = np.array([[[0.9, -0.2, 0.0, 0.0, 0.0, 0.0, 0.0]] * 2])
    residual = np.array([[[0.4, 0.4, -1.0, 0.0, 0.0, 0.0, 0.0]] * 2])
    out = combine(base, residual, 0.5)
    np.testing.assert_allclose(out[0, 0, :3], [1.0, 0.0, -0.5])


def test_an_unscaled_residual_changes_what_the_env_does() -> None:
    env = DualArmParallelEnv(TRACK)
    ones = lambda obs, state: np.ones((len(obs), 2, 7))  # noqa: E731
    env.reset(seed=1)
    actions = residual_controller(resolved_rate_tracker(TRACK), ones, 0.25)(env.sim.observations()[None],
                                                                             env.state()[None])[0]
    base = resolved_rate_tracker(TRACK)(env.sim.observations()[None], env.state()[None])[0]
    np.testing.assert_allclose(actions, np.clip(base + 0.25, -1.0, 1.0))
    env.step({a: actions[i] for i, a in enumerate(AGENTS)})


@pytest.mark.parametrize("base, scale", [("pid", 0.5), (3, 0.5), ("tracker", 0.0), ("tracker", -1.0),
                                         ("tracker", float("nan")), ("tracker", True)])
def test_bad_residual_settings_are_clear_errors(base, scale) -> None:
    with pytest.raises(ValueError, match=r"residual\.(base|scale)"):
        check_residual(base, scale)


def test_bad_residual_train_configs_are_clear_errors() -> None:
    values = default_config("mappo_shield", "track")
    with pytest.raises(ValueError, match=r"residual.base must be one of \['tracker'\] \(or residual: null\)"):
        TrainConfig.from_dict({**values, "residual_base": "ik"})
    with pytest.raises(ValueError, match="residual.scale"):
        TrainConfig.from_dict({**values, "residual_base": "tracker", "residual_scale": 0})
    with pytest.raises(ValueError, match="multi-agent trainer"):
        TrainConfig.from_dict({**default_config("joint", "track"), "residual_base": "tracker"})


def _envs(num_envs: int = 8) -> tuple[BatchedDualArmEnv, BatchedDualArmEnv]:
    return (BatchedDualArmEnv(TRACK, num_envs, seed=5, dtype=torch.float64),
            BatchedDualArmEnv(TRACK, num_envs, seed=5, dtype=torch.float64))


def test_the_residual_adapter_steps_the_base_plus_the_scaled_residual() -> None:
    env_a, env_b = _envs()
    residual = ResidualVecEnv(env_a, resolved_rate_tracker(TRACK), 0.5)
    plain = MultiAgentVecEnv(env_b)
    base = resolved_rate_tracker(TRACK)
    rng = torch.Generator().manual_seed(0)
    for _ in range(25):  # across an episode boundary (max_steps 20): the tracker's memory restarts there
        obs, state = env_b.observe()
        base_actions = torch.as_tensor(base(obs.numpy(), state.numpy()))
        r = 0.2 * torch.randn(16, 7, generator=rng, dtype=torch.float64)
        residual.step(r)
        plain.step(env_to_agent_rows((base_actions + 0.5 * agent_rows_to_env(r)).clamp(-1.0, 1.0)))
        torch.testing.assert_close(env_a.q, env_b.q)
    back, _ = residual._from_env(residual._to_env(r), torch.zeros(8, dtype=torch.bool))
    inside = env_to_agent_rows((residual._base + 0.5 * agent_rows_to_env(r)).abs() < 1.0)
    assert inside.float().mean() > 0.5
    torch.testing.assert_close(back[inside], r[inside], rtol=0, atol=1e-12)  # where nothing was clipped: r itself


def test_a_residual_run_trains_and_deploys_base_plus_residual(tmp_path) -> None:
    values = default_config("mappo_shield", "track")
    values.update(num_envs=16, iterations=2, eval_episodes=4, time_limit_minutes=0.0, compile_env=False,
                  residual_base="tracker", residual_scale=0.5)
    values["env"]["max_steps"] = 20
    values["runner"]["num_steps_per_env"] = 8
    values["runner"]["torch_compile_mode"] = None
    metrics = train(TrainConfig.from_dict(values), tmp_path)
    assert metrics["episodes"] == 4 and "with_safety_filter" in metrics
    loaded = load_controller(tmp_path)
    env = DualArmParallelEnv(loaded.env_config)
    env.reset(seed=0)
    obs, state = env.sim.observations()[None], env.state()[None]
    config, actor, _ = load_run(tmp_path)
    raw = make_controller(actor, config.trainer)(obs, state)
    base = base_controller("tracker", loaded.env_config)(obs, state)
    deployed = loaded.controller(obs, state)
    np.testing.assert_allclose(deployed, combine(base, raw, 0.5), atol=1e-6)
    assert not np.allclose(deployed, base)  # an untrained actor's mean is not zero: the residual is there


@pytest.mark.parametrize("trainer", ["mappo_shield", "ippo"])
def test_a_zero_initialised_residual_starts_as_the_base_controller(trainer) -> None:
    values = default_config(trainer, "track")
    values.update(num_envs=4, compile_env=False, residual_base="tracker", residual_zero_init=True)
    values["runner"]["torch_compile_mode"] = None
    runner = build_runner(TrainConfig.from_dict(values), None, "cpu", seed=0)
    obs = runner.env.get_observations()
    assert torch.count_nonzero(runner.alg.actor(obs)) == 0
    values["residual_zero_init"] = False
    assert torch.count_nonzero(build_runner(TrainConfig.from_dict(values), None, "cpu", seed=0).alg.actor(obs)) > 0
