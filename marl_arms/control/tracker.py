"""The classical tracker: resolved-rate control with the trajectory's velocity as feed-forward.

Per step and arm, with ``l_{t+1}`` the target the env observes (the one the step is scored against), ``l_t`` the
target of the previous step (remembered; at an episode's first step, the hand's own position) and ``p_t`` the hand:

    Δp = (l_{t+1} - l_t) + k · (l_t - p_t)        (feed-forward + proportional, gain k in (0, 1])

``feedforward=False`` drops the first term (the textbook ``q̇ = J⁺ K (p_d - p)``, which lags a moving target by
``(1 - k) / k`` steps of its motion). The hand motion ``Δp`` becomes a damped-least-squares joint step
``Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ Δp`` on the analytic position Jacobian of :mod:`marl_arms.control.ik`. Under the joint modes
that step is the action, a weighted least-norm step (Chan & Dubey, IEEE Trans. Robot. Autom. 1995): a joint that the
plain step moves towards its nearer limit weighs ``1 + limit_gain · |∂H/∂q_i|``, with ``H`` the joint-limit
performance criterion of :func:`limit_weights`, so that the redundant joints take over before it gets there; solved a
second time without the joints that the first solution pushes past a limit (they stop there, and the others make up
the part of the task step the clip would otherwise take away). Under ``action_mode="task"`` the tracker sends the
twist of the plain step, in the arm's base frame: ``Δp`` and the turn ``J_ω Δq`` it brings (holding the hand's
orientation instead drives the joints into their limits over a trajectory, since position targets leave the
orientation free), with no elbow term (the step's null-space part sent as one tracks worse). Either goes through the
env's own speed limit: an action too large for it is scaled down as a whole (its direction kept). On a static target
the feed-forward term is zero after the first step. What each of these choices does to the tracking error is in
docs/results/task-space-pose-tracking.md.

With ``target: pose`` the same law runs on the rotations too (``⊖`` the rotation error of
:mod:`marl_arms.robot.orientation`; the target rotations are recovered from the observed rotation errors and the hand's
FK), and the joint step solves the full 6-D DLS on ``(Δp, 0.1 m · Δφ)`` (:data:`ROTATION_LEVER`: a radian weighs like
10 cm; unweighted, the rotation rows starve the position ones); under ``action_mode="task"`` the twist is
``(Δp, Δφ)`` itself.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.ik import dls_step, geometric_jacobian, joint_limit_gradient
from marl_arms.envs.simulator import POSE_SLOTS, STATE_DIM
from marl_arms.evaluation.episodes import Controller
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, NUM_JOINTS, forward_kinematics
from marl_arms.robot.orientation import rotation_error, rotation_matrix

TARGETS, HANDS, TIME_LEFT = slice(14, 20), slice(20, 26), 33
"""Slots of the global state: the targets l_{t+1}, the end effectors (world, m), the share of the episode left."""
ROTATION_LEVER = 0.1
"""With pose targets the DLS weighs a radian of rotation error like this many metres of position error."""
MID, HALF_RANGE = 0.5 * (JOINT_UPPER + JOINT_LOWER), 0.5 * (JOINT_UPPER - JOINT_LOWER)


def check_tracker(gain: float, damping: float, limit_gain: float = 1.0) -> None:
    """Raises ``ValueError`` naming a bad value: ``gain`` in (0, 1], ``damping`` > 0, ``limit_gain`` >= 0."""
    if not 0.0 < gain <= 1.0:
        raise ValueError(f"tracker gain must be in (0, 1], got {gain!r}")
    if not damping > 0.0:
        raise ValueError(f"tracker damping must be > 0 (m), got {damping!r}")
    if not limit_gain >= 0.0:
        raise ValueError(f"tracker limit_gain must be >= 0 (0: no joint-limit weighting), got {limit_gain!r}")


def _scaled(actions: np.ndarray) -> np.ndarray:
    """Each arm's action scaled down (direction kept) where it leaves [-1, 1]. Shape: (E, 2, 7)."""
    return actions / np.maximum(np.abs(actions).max(-1, keepdims=True), 1.0)


def _to_base(bases: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """World vectors of each arm in that arm's base frame. Shapes: (2, 4, 4), (E, 2, 3) -> (E, 2, 3)."""
    return np.einsum("aji,eaj->eai", bases[:, :3, :3], vectors)


def _step(memory: dict, key: str, target: np.ndarray, hand: np.ndarray, starting: np.ndarray, gain: float,
          feedforward: bool, minus: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> np.ndarray:
    """``(l_{t+1} ⊖ l_t) + k · (l_t ⊖ p_t)`` with ``l_t`` from ``memory[key]`` (the hand at an episode's start);
    stores ``l_{t+1}``. ``minus`` is the difference of the space (vectors, or rotation errors on SO(3))."""
    previous = memory.get(key)
    if previous is None or previous.shape != target.shape:
        previous = hand.copy()
    previous[starting] = hand[starting]
    memory[key] = target.copy()
    return (minus(target, previous) if feedforward else 0.0) + gain * minus(previous, hand)


def limit_weights(q: torch.Tensor, dq: torch.Tensor, gain: float) -> torch.Tensor:
    """Chan & Dubey's joint-limit weights ``w_i = 1 + gain · |∂H/∂q_i|`` for the joints that ``dq`` moves towards
    their nearer limit (1 for the others), with ``H(q) = Σ_i r_i² / (4 (u_i - q_i)(q_i - l_i))`` (r = u - l: 1 at
    mid-range, infinite at a limit). Shapes: q, dq (..., 7) -> (..., 7)."""
    grad = joint_limit_gradient(q)
    return torch.where(dq * grad > 0, 1.0 + gain * grad.abs(), torch.ones_like(q))


def weighted_dls_step(jac: torch.Tensor, step: torch.Tensor, damping: float, weights: torch.Tensor) -> torch.Tensor:
    """The weighted least-norm DLS step ``W⁻¹ Jᵀ (J W⁻¹ Jᵀ + λ² I)⁻¹ e`` (``W = diag(weights)``: a heavy joint moves
    less and the redundant ones make up for it). Shapes: jac (..., K, 7), step (..., K), weights (..., 7) ->
    (..., 7)."""
    scale = weights.rsqrt()
    return dls_step(jac * scale[..., None, :], step, damping) * scale


def limit_aware_step(jac: torch.Tensor, step: torch.Tensor, q: torch.Tensor, damping: float,
                     limit_gain: float, exact_saturation: bool = False) -> torch.Tensor:
    """The weighted DLS joint step for ``step`` (task space; joints heading for a limit weighted by
    :func:`limit_weights`), re-solved once without the joints it would push past their limits: those stop at the
    limit and the others make up the rest of the task step.

    Args:
        jac: Jacobians. Shape: (E, 2, K, 7).
        step: Task-space steps. Shape: (E, 2, K).
        q: Joint angles (rad). Shape: (E, 2, 7).
        damping: λ of the DLS steps.
        limit_gain: Gain of the joint-limit weights.
        exact_saturation: Count as saturated only the joints the limits clip. False (the tracker's, kept so that
            its published figures and the residual policies trained on it stay reproducible) compares
            ``clamp(q + dq) - q`` with ``dq``, which float rounding makes differ on joints far from any limit too,
            so the re-solve runs without an arbitrary subset of the joints.

    Returns:
        Joint steps. Shape: (E, 2, 7).
    """
    lo, hi = torch.as_tensor(JOINT_LOWER, dtype=q.dtype), torch.as_tensor(JOINT_UPPER, dtype=q.dtype)
    weights = limit_weights(q, dls_step(jac, step, damping), limit_gain)
    dq = weighted_dls_step(jac, step, damping, weights)
    clipped = (q + dq).clamp(lo, hi) - q
    if exact_saturation:
        saturated = ((q + dq < lo) | (q + dq > hi))[..., None, :]
        clipped = torch.where(saturated[..., 0, :], clipped, dq)
    else:
        saturated = (clipped != dq)[..., None, :]
    rest = step - (jac @ clipped[..., None])[..., 0]
    extra = weighted_dls_step(torch.where(saturated, 0.0, jac), rest, damping, weights)
    return clipped + torch.where(saturated[..., 0, :], 0.0, extra)


def resolved_rate_tracker(config: EnvConfig, gain: float = 0.5, feedforward: bool = True,
                          damping: float = 0.01, limit_gain: float = 1.0) -> Controller:
    """The tracker of the module docstring as a step controller.

    Args:
        config: The env it drives (action mode, speeds, layout).
        gain: Proportional gain k per step.
        feedforward: Add the target's motion of the step (``l_{t+1} - l_t``).
        damping: λ of the joint-space DLS step (m).
        limit_gain: Gain of the joint-limit weights of the joint step (:func:`limit_weights`; 0: plain DLS).

    Returns:
        ``controller(obs (E, 2, 38), state (E, 37)) -> actions (E, 2, 7)``.
    """
    check_tracker(gain, damping, limit_gain)
    bases, pose = config.resolved_base_poses(), config.target == "pose"
    joint_step = config.max_joint_speed * config.dt
    memory: dict[str, np.ndarray] = {}

    def controller(obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        target, hand = state[:, TARGETS].reshape(-1, 2, 3), state[:, HANDS].reshape(-1, 2, 3)
        q = torch.as_tensor(state[:, : 2 * NUM_JOINTS].reshape(-1, 2, NUM_JOINTS))
        frames = forward_kinematics(q, torch.as_tensor(bases))
        starting = state[:, TIME_LEFT] >= 1.0
        motion = _step(memory, "target", target, hand, starting, gain, feedforward, np.subtract)
        jac = geometric_jacobian(frames)  # world: (E, 2, 6, 7)
        if pose:  # the same law on SO(3): target rotations from the observed rotation errors
            hand_rot = frames[..., -1, :3, :3].numpy()
            target_rot = rotation_matrix(state[:, STATE_DIM:STATE_DIM + POSE_SLOTS].reshape(-1, 2, 3)) @ hand_rot
            turn = _step(memory, "target_rot", target_rot, hand_rot, starting, gain, feedforward,
                         lambda a, b: rotation_error(a, b))
            weight = torch.tensor([1.0] * 3 + [ROTATION_LEVER] * 3, dtype=jac.dtype)  # metres per radian
            task_jac, task_step = jac * weight[:, None], torch.as_tensor(np.concatenate([motion, turn], -1)) * weight
        else:
            task_jac, task_step = jac[..., :3, :], torch.as_tensor(motion)
        task_mode = config.action_mode == "task"  # the env's own DLS maps the twist: no limit-aware re-solve
        dq = (dls_step(task_jac, task_step, damping) if task_mode
              else limit_aware_step(task_jac, task_step, q, damping, limit_gain))
        if not pose:
            turn = (jac[..., 3:, :] @ dq[..., None])[..., 0].numpy()  # the turn that joint step brings
        if task_mode:  # the twist of that joint step (no elbow term)
            linear = _to_base(bases, motion) / (config.max_ee_speed * config.dt)
            angular = _to_base(bases, turn) / (config.max_ee_angular_speed * config.dt)
            return _scaled(np.concatenate([linear, angular, np.zeros((len(state), 2, 1))], -1))
        dq = dq.numpy()
        if config.action_mode == "absolute":  # no speed limit in this mode: the joint target itself
            return np.clip((q.numpy() + dq - MID) / HALF_RANGE, -1.0, 1.0)
        return _scaled(dq / joint_step)

    return controller
