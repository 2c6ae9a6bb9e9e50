"""The single joint-policy agent: one actor for all 14 joints on the global state, one critic, team reward.

It is the baseline MAPPO is compared against: the same network sizes (up to the input and output layers), PPO
settings and env-step budget, but one centralised decision instead of two cooperating agents.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from marl_arms.batched_env import BatchedDualArmEnv
from marl_arms.rsl_rl_env import JointVecEnv


def make_vec_env(env: BatchedDualArmEnv) -> JointVecEnv:
    """The rsl-rl view of ``env`` for this trainer."""
    return JointVecEnv(env)


def policy_observations(obs: np.ndarray | torch.Tensor, state: np.ndarray | torch.Tensor) -> TensorDict:
    """The actor's input for ParallelEnv states: ``{"policy": state}``, batch size E. ``obs`` is unused."""
    state = torch.as_tensor(state, dtype=torch.float32)
    return TensorDict({"policy": state}, batch_size=[state.shape[0]])


def env_actions(actions: torch.Tensor, num_envs: int) -> torch.Tensor:
    """Actor outputs onto both arms. Shape: (E, 14) -> (E, 2, 7)."""
    return actions.reshape(num_envs, 2, -1)
