"""A cheap learning test that can fail: a few dozen MAPPO iterations (bf16 or fp32 update) beat a random policy."""

from __future__ import annotations

import numpy as np
import pytest

from marl_arms.evaluation.episodes import evaluate
from trainers.config import TrainConfig, apply_overrides
from trainers.presets import default_config
from trainers.train import train


@pytest.mark.slow
@pytest.mark.parametrize("mixed_precision", [True, False], ids=["bf16", "fp32"])
def test_mappo_learns_to_reduce_the_position_error(tmp_path, mixed_precision):
    values = apply_overrides(default_config("mappo"), [
        f"runner.algorithm.use_mixed_precision={str(mixed_precision).lower()}", "runner.torch_compile_mode=null",
        "compile_env=false", "num_envs=256", "iterations=40", "runner.algorithm.num_learning_epochs=2",
        "eval_episodes=40", "time_limit_minutes=0",
        "env.max_steps=40",
        "runner.num_steps_per_env=16", "runner.actor.hidden_dims=[64, 64]", "runner.critic.hidden_dims=[64, 64]",
    ])
    config = TrainConfig.from_dict(values)
    trained = train(config, tmp_path)
    rng = np.random.default_rng(0)
    random_policy = evaluate(lambda obs, state: rng.uniform(-1, 1, (obs.shape[0], 2, 7)), config.env_config(),
                             episodes=40, seed=config.eval.seed)
    assert trained["pos_error_mm_mean"] < 0.6 * random_policy["pos_error_mm_mean"], (
        trained["pos_error_mm_mean"], random_policy["pos_error_mm_mean"])
