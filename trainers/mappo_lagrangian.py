"""MAPPO-Lagrangian: MAPPO's actors and centralised critic, plus a centralised cost critic and a learned λ.

The env side is MAPPO's (:class:`trainers.rsl_rl_env.MultiAgentVecEnv` with the global-state critic; it reports the
shared safety cost in ``extras["costs"]``); the algorithm is :class:`trainers.ppo_lagrangian.PPOLagrangian`.
"""

from __future__ import annotations

from trainers.mappo import env_actions, make_vec_env, policy_observations

__all__ = ["env_actions", "make_vec_env", "policy_observations"]
