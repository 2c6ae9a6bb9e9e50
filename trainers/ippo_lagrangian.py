"""IPPO-Lagrangian: IPPO's actors and local critic, plus a local cost critic (on the own observation) and a learned λ.

The twin of :mod:`trainers.mappo_lagrangian` without the centralised critics: the cost critic is a copy of the
critic (:class:`trainers.ppo_lagrangian.PPOLagrangian`), so it sees what IPPO's critic sees.
"""

from __future__ import annotations

from trainers.ippo import env_actions, make_vec_env, policy_observations

__all__ = ["env_actions", "make_vec_env", "policy_observations"]
