"""Single-agent Gymnasium view of the dual-arm env: one agent drives both arms.

Registered as ``marl_arms/DualArmJoint-v0``. Action: ``Box(-1, 1, (14,))`` (arm 0's 7 joints, then arm 1's);
observation: the global state (37, see :mod:`marl_arms.envs.parallel_env`); reward: the sum of both agents' rewards;
``terminated`` is always False, ``truncated`` after ``max_steps``. ``info`` holds both agents' infos under
``arm_0``/``arm_1``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from marl_arms.config import EnvConfig
from marl_arms.envs.parallel_env import AGENTS, DualArmParallelEnv

ENV_ID = "marl_arms/DualArmJoint-v0"


class DualArmJointEnv(gym.Env):
    """Both arms as one agent (the single joint-policy view).

    Args:
        config: An :class:`EnvConfig` or a dict of its fields.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        **overrides: Config fields that override ``config``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, config: EnvConfig | dict | None = None, render_mode: str | None = None, **overrides: Any):
        self.parallel = DualArmParallelEnv(config, render_mode=render_mode, **overrides)
        self.render_mode = render_mode
        self.observation_space = self.parallel.state_space
        self.action_space = gym.spaces.Box(-1.0, 1.0, (14,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        _, infos = self.parallel.reset(seed=seed, options=options)
        return self.parallel.state(), infos

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.asarray(action)
        if a.shape != (14,):
            raise ValueError(f"action must have shape (14,) (7 joints per arm), got shape {a.shape}")
        _, rewards, _, truncations, infos = self.parallel.step({AGENTS[0]: a[:7], AGENTS[1]: a[7:]})
        return self.parallel.state(), float(sum(rewards.values())), False, bool(truncations[AGENTS[0]]), infos

    def render(self) -> np.ndarray | None:
        return self.parallel.render()

    def close(self) -> None:
        self.parallel.close()


def register() -> None:
    """Registers :data:`ENV_ID` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="marl_arms.envs.gym_env:DualArmJointEnv")
