"""Forward kinematics of the paper's 7-DOF anthropomorphic arm (Table 1, Denavit-Hartenberg).

Each joint contributes ``^{i-1}A_i = T_{z,θ}(θ_i) T_{z,d}(d_i) T_{x,a}(a_i) T_{x,α}(α_i)`` with
``θ_i = θ_i^{table} + q_i``: Table 1's θ column is a constant offset and ``q_i`` (radians) lies in the table's range.
Lengths are converted from the table's centimetres to metres.

The geometry that follows from the table: frames 0, 1, 2 share the shoulder origin; the upper arm (0.30 m) runs
along ``z_2`` to the elbow (frames 3, 4); the forearm (0.25 m) runs along ``z_4`` to the wrist (frames 5, 6); the
hand (0.10 m) runs along ``x_7`` to the end effector (frame 7's origin). At ``q = 0`` the upper arm points along
``-x_0`` and the forearm along ``+y_0``.
"""

from __future__ import annotations

import math

import numpy as np

from marl_arms.backend import Array, as_like, namespace

NUM_JOINTS = 7

DH_THETA_OFFSET = np.deg2rad([180.0, -90.0, -90.0, -90.0, -90.0, -90.0, 0.0])
"""Table 1, θ column: constant offsets added to the joint angles q (rad). Shape: (7,)."""
DH_ALPHA = np.deg2rad([90.0, 90.0, 90.0, 90.0, 90.0, 90.0, 0.0])
"""Table 1, α column (rad). Shape: (7,)."""
DH_A = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.10])
"""Table 1, a column, in metres (the table gives -10 cm). Shape: (7,)."""
DH_D = np.array([0.0, 0.0, -0.30, 0.0, 0.25, 0.0, 0.0])
"""Table 1, d column, in metres (the table gives -30 cm and 25 cm). Shape: (7,)."""
JOINT_LOWER = np.deg2rad([-90.0, -20.0, -45.0, -70.0, -90.0, -45.0, -70.0])
"""Table 1, lower end of the range of θ_i, as a limit on q_i (rad). Shape: (7,)."""
JOINT_UPPER = np.deg2rad([90.0, 90.0, 45.0, 90.0, 90.0, 45.0, 70.0])
"""Table 1, upper end of the range of θ_i, as a limit on q_i (rad). Shape: (7,)."""

UPPER_ARM_LENGTH = abs(DH_D[2])
FOREARM_LENGTH = abs(DH_D[4])
HAND_LENGTH = abs(DH_A[6])
REACH = UPPER_ARM_LENGTH + FOREARM_LENGTH + HAND_LENGTH


def dh_transform(theta: Array, d: float, a: float, alpha: float) -> Array:
    """One joint's homogeneous transform ``T_{z,θ}(θ) T_{z,d}(d) T_{x,a}(a) T_{x,α}(α)``.

    Args:
        theta: Joint angle θ (rad), offset included. Shape: (...,).
        d: Shift along z (m).
        a: Shift along x (m).
        alpha: Twist about x (rad).

    Returns:
        The transform. Shape: (..., 4, 4).
    """
    xp = namespace(theta)
    c, s = xp.cos(theta), xp.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    zero, one = xp.zeros_like(c), xp.ones_like(c)
    rows = [
        [c, -s * ca, s * sa, a * c],
        [s, c * ca, -c * sa, a * s],
        [zero, zero + sa, zero + ca, zero + d],
        [zero, zero, zero, one],
    ]
    return xp.stack([xp.stack(row, -1) for row in rows], -2)


def forward_kinematics(q: Array, base_pose: Array | None = None) -> Array:
    """Transforms of frames 0..7 of one arm.

    numpy in -> numpy out, torch in -> torch out (differentiable, on ``q``'s device and dtype).

    Args:
        q: Joint angles (rad), Table 1's offsets excluded. Shape: (..., 7).
        base_pose: Optional base pose in the world; when given, the frames are returned in the world instead of
            the arm's base frame. Shape: (4, 4) or broadcastable to (..., 4, 4).

    Returns:
        ``^0T_k`` (or ``world T_k``) for k = 0..7; the end effector is ``[..., 7, :3, 3]``. Shape: (..., 8, 4, 4).
    """
    if q.shape[-1] != NUM_JOINTS:
        raise ValueError(f"q must have shape (..., {NUM_JOINTS}), got {tuple(q.shape)}")
    xp = namespace(q)
    theta = q + as_like(DH_THETA_OFFSET, q)
    eye = as_like(np.eye(4), q)
    current = eye.expand(*q.shape[:-1], 4, 4) if xp is not np else np.broadcast_to(eye, (*q.shape[:-1], 4, 4))
    if base_pose is not None:
        current = as_like(base_pose, q) @ current
    frames = [current]
    for i in range(NUM_JOINTS):
        current = current @ dh_transform(theta[..., i], DH_D[i], DH_A[i], DH_ALPHA[i])
        frames.append(current)
    return xp.stack(frames, -3)


def end_effector_position(q: Array, base_pose: Array | None = None) -> Array:
    """Position of the end effector (frame 7's origin). Shape: (..., 3)."""
    return forward_kinematics(q, base_pose)[..., NUM_JOINTS, :3, 3]


def euler_zyx(rotation: Array) -> Array:
    """Z-Y-X Euler angles (yaw ψ, pitch θ, roll φ) of rotation matrices, the paper's φ_i.

    ``R = R_z(ψ) R_y(θ) R_x(φ)``; at the singularity ``|θ| = 90°`` roll is reported as 0.

    Args:
        rotation: Rotation matrices. Shape: (..., 3, 3).

    Returns:
        ``(ψ, θ, φ)`` in radians. Shape: (..., 3).
    """
    xp = namespace(rotation)
    r00, r10, r20 = rotation[..., 0, 0], rotation[..., 1, 0], rotation[..., 2, 0]
    r21, r22 = rotation[..., 2, 1], rotation[..., 2, 2]
    yaw = xp.arctan2(r10, r00)
    pitch = xp.arctan2(-r20, xp.sqrt(r00 * r00 + r10 * r10))
    roll = xp.arctan2(r21, r22)
    return xp.stack([yaw, pitch, roll], -1)


def end_effector_pose(q: Array, base_pose: Array | None = None) -> tuple[Array, Array]:
    """End-effector position and Z-Y-X Euler angles, the paper's ``l_i = <p_i, φ_i>``.

    Returns:
        ``(p, φ)``, shapes (..., 3) and (..., 3).
    """
    tip = forward_kinematics(q, base_pose)[..., NUM_JOINTS, :, :]
    return tip[..., :3, 3], euler_zyx(tip[..., :3, :3])


def clip_to_limits(q: Array) -> tuple[Array, Array]:
    """Clips joint angles into Table 1's ranges.

    Args:
        q: Joint angles (rad). Shape: (..., 7).

    Returns:
        ``(clipped q, number of joints clipped)``, shapes (..., 7) and (...,).
    """
    xp = namespace(q)
    lo, hi = as_like(JOINT_LOWER, q), as_like(JOINT_UPPER, q)
    clipped = xp.minimum(xp.maximum(q, lo), hi)
    return clipped, (clipped != q).sum(-1)
