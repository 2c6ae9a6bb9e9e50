"""What a motion would cost the arms' drives: energy, effort, peak torque, torque-limit steps, time of motion.

Small pure functions of a trajectory's drive torques ``τ`` and joint velocities ``q̇`` over its ``T`` env steps
(:meth:`marl_arms.robot.dynamics.DualArmDynamics.trajectory_torques`: ``q̇_t`` over step t, ``τ_t`` applied during
it), time first, the joints last; numpy or torch. Each reduces the time axis and the last (joint) axis, so one
arm's figure comes from ``(T, ..., 7)`` and both arms' together from the same function on ``(T, ..., 14)``
(``τ.reshape(T, -1, 14)``, the limits tiled). The definitions (docs/dynamics.md):

=======================  ============================================================================================
mechanical energy        ``Σ_t Σ_i |τ_i q̇_i| dt`` (J): the work of the drives, braking counted as spent
effort                   ``Σ_t Σ_i τ_i² dt`` (N² m² s): the integral of squared torque (the copper losses' shape)
peak torque share        ``max_t max_i |τ_i| / τ_max,i``: > 1 when a drive could not give the motion
torque-limit steps       steps with ``|τ_i| > τ_max,i`` for some joint
time to rest             the last step with some ``|q̇_i| >`` :data:`REST_SPEED` (0 when it never moves): the steps
                         until the arm is at rest for the rest of the episode
=======================  ============================================================================================
"""

from __future__ import annotations

import numpy as np

from marl_arms.backend import Array, as_like, namespace

REST_SPEED = 0.01
"""An arm is at rest while every joint turns slower than this (rad/s: 0.5 mrad per step at the default dt of
0.05 s, 1 % of the default ``max_joint_speed``)."""


def _amax(x: Array, axis: int) -> Array:
    """The maximum over ``axis`` (numpy's ``max``, torch's ``amax``)."""
    return x.max(axis) if namespace(x) is np else x.amax(axis)


def mechanical_energy(tau: Array, qd: Array, dt: float) -> Array:
    """``Σ_t Σ_i |τ_i q̇_i| dt``.

    Args:
        tau: Drive torques (N m). Shape: (T, ..., J).
        qd: Joint velocities during the same steps (rad/s). Shape: (T, ..., J).
        dt: The env's step (s).

    Returns:
        Energy (J). Shape: (...,).
    """
    return abs(tau * qd).sum(-1).sum(0) * dt


def effort(tau: Array, dt: float) -> Array:
    """``Σ_t Σ_i τ_i² dt``.

    Args:
        tau: Drive torques (N m). Shape: (T, ..., J).
        dt: The env's step (s).

    Returns:
        Effort (N² m² s). Shape: (...,).
    """
    return (tau * tau).sum(-1).sum(0) * dt


def torque_share(tau: Array, limits: Array) -> Array:
    """Each torque as a share of its joint's limit, ``|τ_i| / τ_max,i``.

    Args:
        tau: Drive torques (N m). Shape: (..., J).
        limits: Torque limits (N m). Shape: (J,).

    Returns:
        Shape: (..., J).
    """
    return abs(tau) / as_like(limits, tau)


def peak_torque_share(tau: Array, limits: Array) -> Array:
    """``max_t max_i |τ_i| / τ_max,i``.

    Args:
        tau: Drive torques (N m). Shape: (T, ..., J).
        limits: Torque limits (N m). Shape: (J,).

    Returns:
        Shape: (...,).
    """
    return _amax(_amax(torque_share(tau, limits), -1), 0)


def over_limit(tau: Array, limits: Array) -> Array:
    """Whether some joint's torque exceeds its limit.

    Args:
        tau: Drive torques (N m). Shape: (..., J).
        limits: Torque limits (N m). Shape: (J,).

    Returns:
        Booleans. Shape: (...,).
    """
    return (torque_share(tau, limits) > 1.0).any(-1)


def torque_limit_steps(tau: Array, limits: Array) -> Array:
    """Steps with some joint's torque over its limit.

    Args:
        tau: Drive torques (N m). Shape: (T, ..., J).
        limits: Torque limits (N m). Shape: (J,).

    Returns:
        Counts. Shape: (...,).
    """
    return over_limit(tau, limits).sum(0)


def moving(qd: Array, rest_speed: float = REST_SPEED) -> Array:
    """Whether some joint turns faster than ``rest_speed``.

    Args:
        qd: Joint velocities (rad/s). Shape: (..., J).
        rest_speed: The rest threshold (rad/s).

    Returns:
        Booleans. Shape: (...,).
    """
    return (abs(qd) > rest_speed).any(-1)


def time_to_rest(qd: Array, rest_speed: float = REST_SPEED) -> Array:
    """The last step (1..T) in which the arm moves (:func:`moving`), 0 when it never does.

    Args:
        qd: Joint velocities over steps 1..T (rad/s). Shape: (T, ..., J).
        rest_speed: The rest threshold (rad/s).

    Returns:
        Steps. Shape: (...,).
    """
    step = as_like(np.arange(1, qd.shape[0] + 1), qd).reshape(-1, *[1] * (qd.ndim - 2))  # (T, 1, ...)
    return _amax(moving(qd, rest_speed) * step, 0)
