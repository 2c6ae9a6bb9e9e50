"""The single joint-policy agent: one actor for all 14 joints on both agents' observations, one critic, team reward.

Its input is both observations side by side (everything in the global state, in each arm's own frame, plus both
fine errors), so it sees whatever either MAPPO actor sees.

It is the baseline MAPPO is compared against: the same network sizes (up to the input and output layers), PPO
settings and env-step budget, but one centralised decision instead of two cooperating agents.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from marl_arms.envs.batched_env import BatchedDualArmEnv
from trainers.rsl_rl_env import JointVecEnv


def make_vec_env(env: BatchedDualArmEnv) -> JointVecEnv:
    """The rsl-rl view of ``env`` for this trainer."""
    return JointVecEnv(env)


def policy_observations(obs: np.ndarray | torch.Tensor, state: np.ndarray | torch.Tensor) -> TensorDict:
    """The actor's input for ParallelEnv observations: ``{"policy": both observations}``, shape (E, 2 · O) with
    O = 38 on the default env (:func:`marl_arms.envs.simulator.observation_dim`), batch size E.

    ``state`` is unused.
    """
    obs = torch.as_tensor(obs, dtype=torch.float32)
    return TensorDict({"policy": obs.reshape(obs.shape[0], -1)}, batch_size=[obs.shape[0]])


def env_actions(actions: torch.Tensor, num_envs: int) -> torch.Tensor:
    """Actor outputs onto both arms. Shape: (E, 14) -> (E, 2, 7)."""
    return actions.reshape(num_envs, 2, -1)
