"""Stall guidance: the classical tracker's step, through the safety filter, where a training arm has stopped short.

The reach failures of the main job are fixed points of the learned policy, not walls: restarted from where a failed
episode ended, the classical tracker (proportional control with joint-limit weights) reaches the target from 46 of
47 such states, the policy itself from 14 (``scripts/stall_rescue.py``, docs/results/reach.md). Shield distillation
teaches the policy what the filter makes of its actions, and the filter has nothing to say where an arm stands still
far from the other one. Stall guidance (``runner.algorithm.stall_error``, off by default) adds a second kind of
distillation target, in the spirit of DAgger: at a rollout step where an arm

* is more than ``stall_error`` from its target,
* comes less than ``stall_progress`` closer to it in the step its action asks for (after the joint limits: an arm
  pushing into a limit makes no progress; nor does one that moves without closing in, as stalled policies do at
  7-22 % of their largest joint step, measured on the released policy's failed episodes), and
* keeps more than ``stall_clearance`` from the other arm (outside the clearance hinge's band: where the arms are
  close, waiting may be the cooperation the shared terms ask for, and that is left to the policy),

the row's target is that arm's tracker action, with the other arm's own action, through the filter at the shield
distillation's margins. Nothing is stepped: the env steps the policy's own sampled action as before.

Only for static targets (``reach``, ``cross``) and joint-space ``delta`` actions, the main job's setting.
"""

from __future__ import annotations

import math

import torch

from marl_arms.batched_env import BatchedDualArmEnv
from marl_arms.config import STATIC_TASKS
from marl_arms.tracker import limit_aware_step

TRACKER_GAIN, TRACKER_DAMPING, TRACKER_LIMIT_GAIN = 0.5, 0.01, 1.0
"""The guide's tracker: :func:`marl_arms.tracker.resolved_rate_tracker`'s defaults (its step on a static target)."""


def check_stall_guide(stall_error: float | None, stall_progress: float, stall_clearance: float) -> None:
    """Raises ``ValueError`` naming a bad setting: ``stall_error`` None (off) or a number in (0, 1] m,
    ``stall_progress`` in (0, 0.05] m per step, ``stall_clearance`` a number >= 0 m."""
    def number(value: object) -> bool:
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)

    if stall_error is not None and not (number(stall_error) and 0.0 < stall_error <= 1.0):
        raise ValueError(f"runner.algorithm.stall_error must be null (no stall guidance) or a number in (0, 1] m, "
                         f"got {stall_error!r}")
    if not (number(stall_progress) and 0.0 < stall_progress <= 0.05):
        raise ValueError(f"runner.algorithm.stall_progress must be a number in (0, 0.05] m per step, "
                         f"got {stall_progress!r}")
    if not (number(stall_clearance) and stall_clearance >= 0.0):
        raise ValueError(f"runner.algorithm.stall_clearance must be a number >= 0 m, got {stall_clearance!r}")


def check_guidable(env: BatchedDualArmEnv) -> None:
    """Raises ``ValueError`` unless ``env`` has static targets and ``delta`` actions and the filter in the loop."""
    config = env.config
    if config.task not in STATIC_TASKS or config.action_mode != "delta":
        raise ValueError(f"stall guidance needs a static-target task {list(STATIC_TASKS)} and action_mode 'delta', "
                         f"got task {config.task!r}, action_mode {config.action_mode!r}")
    if env.safety_filter_margin is None:
        raise ValueError("stall guidance needs the safety filter in the loop (train_safety_filter: true)")


def stalled_arms(error: torch.Tensor, next_error: torch.Tensor, clearance: torch.Tensor, stall_error: float,
                 stall_progress: float, stall_clearance: float) -> torch.Tensor:
    """Which arms are stalled (module docstring).

    Args:
        error: Each arm's distance to its target (m). Shape: (N, 2).
        next_error: The same after the step asked for. Shape: (N, 2).
        clearance: Signed inter-arm distance of each env (m). Shape: (N,).
        stall_error, stall_progress, stall_clearance: The thresholds (:func:`check_stall_guide`).

    Returns:
        Shape: (N, 2), bool.
    """
    slow = error - next_error < stall_progress
    return (error > stall_error) & slow & (clearance > stall_clearance)[:, None]


def tracker_actions(env: BatchedDualArmEnv, env_ids: torch.Tensor | None = None) -> torch.Tensor:
    """The tracker's ``delta`` actions towards each arm's static target at the env's current state: the joint-limit
    weighted DLS step for ``gain · (target - hand)`` (:func:`marl_arms.tracker.limit_aware_step`, re-solved without
    the joints the limits clip), each arm's scaled down as a whole where it leaves [-1, 1].

    Args:
        env: The batched env.
        env_ids: The envs to compute it for (indices, shape (K,)); None: all N.

    Returns:
        Shape: (N, 2, 7), or (K, 2, 7) with ``env_ids``.
    """
    rows = slice(None) if env_ids is None else env_ids
    q = env.q[rows]
    jac = env.fk.jacobian(q)[..., :3, :].double()  # world position Jacobian: (K, 2, 3, 7)
    error = (env.target_pos[rows, 0] - env.ee_pos[rows]).double()  # (K, 2, 3)
    dq = limit_aware_step(jac, TRACKER_GAIN * error, q.double(), TRACKER_DAMPING, TRACKER_LIMIT_GAIN,
                          exact_saturation=True)  # the tracker's float64, as in evaluation
    actions = dq / (env.config.max_joint_speed * env.config.dt)
    return (actions / actions.abs().amax(-1, keepdim=True).clamp_min(1.0)).to(env.dtype)


def guide_actions(env: BatchedDualArmEnv, actions: torch.Tensor, stall_error: float, stall_progress: float,
                  stall_clearance: float, margin: float | None = None, fast_margin: float | None = None
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """The guidance targets at the env's current state; nothing is stepped.

    The stall test runs on the whole batch (one forward kinematics); the tracker and the filter only on the envs with
    a stalled arm (under 1 % of a rollout's envs once the policy reaches), with the answers of whole-batch calls.

    Args:
        env: The batched env (static targets, ``delta`` actions, the filter in the loop: :func:`check_guidable`).
        actions: The policy's (mean) actions, validated. Shape: (N, 2, 7).
        stall_error, stall_progress, stall_clearance: The stall thresholds (:func:`stalled_arms`).
        margin, fast_margin: The filter's margins for the targets
            (:meth:`marl_arms.batched_env.BatchedDualArmEnv.shield_actions`).

    Returns:
        ``(targets (N, 2, 7), guided (N, 2))``: where an arm is stalled, the filter's answer to its tracker action
        beside the other arm's ``actions``; elsewhere ``actions``.
    """
    check_guidable(env)
    q_next, _ = env.next_q(actions)
    target = env.target_pos[:, 0]
    error = (target - env.ee_pos).norm(dim=-1)
    next_error = (target - env.fk.origins_joint_first(q_next)[-1].permute(2, 1, 0)).norm(dim=-1)
    guided = stalled_arms(error, next_error, env.clearance, stall_error, stall_progress, stall_clearance)
    ids = guided.any(1).nonzero()[:, 0]
    if not len(ids):
        return actions, guided
    stalled, own = guided[ids, :, None], actions[ids]
    mixed = torch.where(stalled, tracker_actions(env, ids).to(actions), own)
    safe, _ = env.shield_actions(mixed, margin, fast_margin, ids)
    targets = actions.clone()
    targets[ids] = torch.where(stalled, safe.to(actions), own)
    return targets, guided
