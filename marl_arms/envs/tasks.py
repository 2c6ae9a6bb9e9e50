"""Targets and start configurations for the ``reach`` and ``track`` tasks (the ParallelEnv's ρ0).

Targets are made as in step 2 of the paper: joint angles drawn uniformly within Table 1's ranges, then forward
kinematics. Only collision-free pairs are kept (inter-arm clearance and both self distances >= D), so every episode
is solvable.

* ``reach``: one static target configuration per arm; the start is another collision-free configuration.
* ``cross``: ``reach`` where the arms must pass each other. The mid-plane is the plane that bisects the two
  shoulder origins (``y = 0`` in the default layout). Each arm's target end effector lies at least ``cross_margin``
  past it, on the other arm's side, and each arm starts with its end effector at least ``cross_margin`` on its own
  side. Each arm's target and start configurations are drawn per arm (uniform within the ranges, kept when the end
  effector is on the asked side), then paired and kept when collision-free, so no episode is wasted on a rejected
  partner.
* ``track``: each arm follows ``q*(t) = c + A sin(ω t + φ)`` per joint — smooth, inside the joint limits, with peak
  joint speed at most ``track_speed_fraction * max_joint_speed`` — and its target trajectory is
  ``l(t) = FK(q*(t))``; the whole trajectory pair is collision-free. The arms start on it, at ``q*(0)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from marl_arms.backend import Array, as_like, namespace
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER

TRACK_FREQ_RANGE_HZ = (0.1, 0.4)
"""Range of the joint oscillation frequencies of a tracking trajectory."""


@dataclass
class TrajectoryParams:
    """Per-joint sinusoid parameters of a tracking trajectory ``c + A sin(ω t + φ)`` (numpy or torch).

    Attributes:
        centre: c (rad). Shape: (..., 2, 7).
        amplitude: A (rad). Shape: (..., 2, 7).
        omega: ω (rad/s). Shape: (..., 2, 7).
        phase: φ (rad). Shape: (..., 2, 7).
    """

    centre: Array
    amplitude: Array
    omega: Array
    phase: Array


def trajectory_q(params: TrajectoryParams, time_s: Array | float) -> Array:
    """Joint configuration of the trajectory at ``time_s`` (s; shape broadcastable to (...,)). Shape: (..., 2, 7)."""
    xp = namespace(params.centre)
    if not isinstance(time_s, float):
        time_s = time_s[..., None, None]
    return params.centre + params.amplitude * xp.sin(params.omega * time_s + params.phase)


def trajectory_from_uniform(u: Array, max_amplitude: float, peak_speed: float) -> TrajectoryParams:
    """Maps uniform samples in [0, 1) onto trajectory parameters (numpy or torch).

    Args:
        u: Uniform samples. Shape: (..., 4, 2, 7): centre, amplitude, frequency and phase draws.
        max_amplitude: Largest amplitude as a share of the room to the nearer joint limit.
        peak_speed: Largest joint speed ``A ω`` (rad/s).
    """
    xp = namespace(u)
    lo, hi = _limits_like(u)
    centre = lo + u[..., 0, :, :] * (hi - lo)
    room = xp.minimum(centre - lo, hi - centre)
    f_lo, f_hi = TRACK_FREQ_RANGE_HZ
    omega = 2.0 * math.pi * (f_lo + u[..., 2, :, :] * (f_hi - f_lo))
    amplitude = xp.minimum(u[..., 1, :, :] * max_amplitude * room, peak_speed / omega)
    return TrajectoryParams(centre, amplitude, omega, 2.0 * math.pi * u[..., 3, :, :])


def uniform_configs(u: Array) -> Array:
    """Maps uniform samples in [0, 1) onto joint angles uniform within Table 1's ranges. Shape: same as ``u``."""
    lo, hi = _limits_like(u)
    return lo + u * (hi - lo)


def _limits_like(u: Array) -> tuple[Array, Array]:
    return as_like(JOINT_LOWER, u), as_like(JOINT_UPPER, u)


def mid_plane(base_poses: Array) -> tuple[Array, Array]:
    """The plane bisecting the two shoulder origins: ``(unit normal from arm 0 towards arm 1 (3,), point (3,))``."""
    xp = namespace(base_poses)
    p0, p1 = base_poses[0, :3, 3], base_poses[1, :3, 3]
    axis = p1 - p0
    return axis / xp.sqrt((axis * axis).sum()), 0.5 * (p0 + p1)


def past_mid_plane(ee: Array, normal: Array, point: Array) -> Array:
    """How far each arm's end effector lies past the mid-plane on the other arm's side (m; negative: own side).

    Args:
        ee: End-effector positions (world). Shape: (..., 2, 3).
        normal: Unit normal from arm 0 towards arm 1. Shape: (3,).
        point: A point of the plane. Shape: (3,).

    Returns:
        Signed distances. Shape: (..., 2).
    """
    towards_arm_1 = ((ee - as_like(point, ee)) * as_like(normal, ee)).sum(-1)
    return towards_arm_1 * as_like([1.0, -1.0], ee)


def on_side(past: Array, margin: float, beyond: bool) -> Array:
    """``past >= margin`` (the other arm's side) when ``beyond``, else ``past <= -margin`` (the own side)."""
    return past >= margin if beyond else past <= -margin


def is_collision_free(clearance: Array, self_distance: Array, threshold: float) -> Array:
    """True where the inter-arm clearance and both self distances are at least D. Shape: (...,)."""
    return (clearance >= threshold) & (self_distance >= threshold).all(-1)
