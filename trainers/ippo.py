"""IPPO: the MAPPO actors with a critic on the local observation only (the ablation of the centralised critic).

Everything else — shared actor with the agent one-hot, network sizes, PPO settings, budget — equals MAPPO.
"""

from __future__ import annotations

from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.evaluation.episodes import Controller
from trainers.mappo import env_actions, policy_observations
from trainers.rsl_rl_env import MultiAgentVecEnv, multi_agent_vec_env

CRITIC = "local"

__all__ = ["make_vec_env", "policy_observations", "env_actions"]


def make_vec_env(env: BatchedDualArmEnv, residual: tuple[Controller, float] | None = None) -> MultiAgentVecEnv:
    """The rsl-rl view of ``env`` for this trainer (critic group = the local observation + one-hot).
    ``residual = (base, scale)``: actions are residuals on ``base`` (:class:`trainers.rsl_rl_env.ResidualVecEnv`)."""
    return multi_agent_vec_env(env, CRITIC, residual)
