"""The joint-goal follower: straight joint-space motion towards observe_joint_goal's IK goal (a residual base)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.controllers import joint_goal_follower
from marl_arms.control.residual import base_controller
from marl_arms.envs.batched_env import BatchedDualArmEnv


def test_follower_ends_on_the_goal_at_the_speed_limit() -> None:
    config = EnvConfig(observe_joint_goal=True)
    env = BatchedDualArmEnv(config, 16, dtype=torch.float64, seed=4)
    follow, goal = joint_goal_follower(config), env.goal_q.clone()
    for _ in range(config.max_steps - 1):  # the last step would auto-reset
        before = env.q.clone()
        obs, state = env.observe()
        actions = follow(obs.numpy(), state.numpy())
        assert np.abs(actions).max() <= 1.0
        env.step(torch.as_tensor(actions))
        step = config.max_joint_speed * config.dt
        assert float((env.q - before).abs().max()) <= step + 1e-12
    far = (goal - env.q).abs().amax((1, 2))
    assert float(far.max()) < 1e-9  # every joint path is at most 99 steps long here


def test_follower_is_a_residual_base() -> None:
    config = EnvConfig(observe_joint_goal=True)
    obs = np.zeros((3, 2, 66))
    assert base_controller("joint_goal", config)(obs, np.zeros((3, 65))).shape == (3, 2, 7)


@pytest.mark.parametrize("overrides", [{}, {"observe_joint_goal": True, "action_mode": "task"}])
def test_follower_needs_the_goal_and_joint_actions(overrides: dict) -> None:
    with pytest.raises(ValueError, match="needs observe_joint_goal=True and a joint action mode"):
        joint_goal_follower(EnvConfig(**overrides))
