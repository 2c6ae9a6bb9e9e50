"""The single-agent Gymnasium view: registered, passes Gymnasium's checker, drives both arms."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import marl_arms  # noqa: F401 - registers the id
from marl_arms.envs.gym_env import ENV_ID
from marl_arms.envs.layout_spec import STATE_DIM
from marl_arms.envs.parallel_env import reward_terms


def test_registered_and_passes_check_env():
    env = gym.make(ENV_ID, max_steps=10)
    check_env(env.unwrapped)
    assert env.action_space.shape == (14,) and env.observation_space.shape == (STATE_DIM,)


def test_reward_is_the_sum_of_both_agents():
    env = gym.make(ENV_ID, max_steps=5).unwrapped
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(np.full(14, 0.3, np.float32))
    parts = [sum(reward_terms(info[a]).values()) for a in ("arm_0", "arm_1")]
    assert np.isclose(reward, sum(parts)) and not terminated and not truncated


def test_wrong_shape_is_rejected():
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"\(14,\)"):
        env.step(np.zeros(7, np.float32))
