"""MAPPO: decentralised actors, a centralised critic on the global state (Yu et al., 2022).

Both arms are agent-rows of one batch. The actor (one network shared by both arms) sees the agent's local
observation (in its own base frame) + agent one-hot, 38 + 2 = 40 inputs on the default env; the critic sees the
agent-specific global state (the global state + the actor's input), 37 + 40 = 77 inputs (the pose and
joint-motion options of the env add slots to both). Observation normalisation (``obs_normalization``) is on for both
models; large batches (``num_envs`` × 2 agents × ``num_steps_per_env``: 1,024 × 2 × 24 in the default configs) and
5 epochs follow the paper's recipe. rsl-rl's ``PPO`` and ``MLPModel`` do the learning.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.evaluation.episodes import Controller
from trainers.rsl_rl_env import MultiAgentVecEnv, multi_agent_vec_env

CRITIC = "global"


def make_vec_env(env: BatchedDualArmEnv, residual: tuple[Controller, float] | None = None) -> MultiAgentVecEnv:
    """The rsl-rl view of ``env`` for this trainer. ``residual = (base, scale)``: actions
    are residuals on ``base`` (:class:`trainers.rsl_rl_env.ResidualVecEnv`)."""
    return multi_agent_vec_env(env, CRITIC, residual)


def policy_observations(obs: np.ndarray | torch.Tensor, state: np.ndarray | torch.Tensor) -> TensorDict:
    """The actor's input for ParallelEnv observations, laid out as :class:`MultiAgentVecEnv` lays it out.

    Args:
        obs: Per-agent observations. Shape: (E, 2, O), O = 38 on the default env
            (:func:`marl_arms.envs.simulator.observation_dim`).
        state: Global states (unused: the actor sees the local observation only). Shape: (E, S), S = 37 on the
            default env.

    Returns:
        ``{"policy": local observation + one-hot}``, shape (2E, O + 2) (env-major rows).
    """
    obs = torch.as_tensor(obs, dtype=torch.float32)
    e = obs.shape[0]
    one_hot = torch.eye(2).repeat(e, 1)
    return TensorDict({"policy": torch.cat([obs.reshape(2 * e, -1), one_hot], 1)}, batch_size=[2 * e])


def env_actions(actions: torch.Tensor, num_envs: int) -> torch.Tensor:
    """Actor outputs onto both arms. Shape: (2E, 7) -> (E, 2, 7)."""
    return actions.reshape(num_envs, 2, -1)
