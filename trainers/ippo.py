"""IPPO: the MAPPO actors with a critic on the local observation only (the ablation of the centralised critic).

Everything else — shared actor with the agent one-hot, network sizes, PPO settings, budget — equals MAPPO.
"""

from __future__ import annotations

from marl_arms.batched_env import BatchedDualArmEnv
from marl_arms.rsl_rl_env import MultiAgentVecEnv
from trainers.mappo import env_actions, policy_observations

CRITIC = "local"

__all__ = ["make_vec_env", "policy_observations", "env_actions"]


def make_vec_env(env: BatchedDualArmEnv) -> MultiAgentVecEnv:
    """The rsl-rl view of ``env`` for this trainer (critic group = the local observation + one-hot)."""
    return MultiAgentVecEnv(env, critic=CRITIC)
