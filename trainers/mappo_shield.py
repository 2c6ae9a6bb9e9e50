"""MAPPO with shield distillation: MAPPO's actors and centralised critic, trained with the safety filter in the loop
and a supervised term that pulls the actor's mean action towards the shield targets (what the safety filter makes of
that action).

The env side is MAPPO's (:class:`trainers.rsl_rl_env.MultiAgentVecEnv` with the global-state critic, whose
``shield`` gives the shield targets); the algorithm is :class:`trainers.ppo_shield.PPOShieldDistillation`.
"""

from __future__ import annotations

from trainers.mappo import env_actions, make_vec_env, policy_observations

__all__ = ["env_actions", "make_vec_env", "policy_observations"]
