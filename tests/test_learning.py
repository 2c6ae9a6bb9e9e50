"""A cheap learning test that can fail: a few dozen MAPPO iterations beat a random policy clearly."""

from __future__ import annotations

import numpy as np

from marl_arms.evaluation import evaluate
from trainers.config import TrainConfig, apply_overrides
from trainers.defaults import default_config
from trainers.train import train


def test_mappo_learns_to_reduce_the_position_error(tmp_path):
    values = apply_overrides(default_config("mappo"), [
        "num_envs=256", "iterations=40", "eval_episodes=40", "time_limit_minutes=0", "env.max_steps=40",
        "runner.num_steps_per_env=16", "runner.actor.hidden_dims=[64, 64]", "runner.critic.hidden_dims=[64, 64]",
    ])
    config = TrainConfig.from_dict(values)
    trained = train(config, tmp_path)
    rng = np.random.default_rng(0)
    random_policy = evaluate(lambda obs, state: rng.uniform(-1, 1, (obs.shape[0], 2, 7)), config.env_config(),
                             episodes=40, seed=config.eval_seed)
    assert trained["pos_error_mm_mean"] < 0.6 * random_policy["pos_error_mm_mean"], (
        trained["pos_error_mm_mean"], random_policy["pos_error_mm_mean"])
