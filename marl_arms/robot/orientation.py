"""Orientation errors of pose targets: the geodesic angle and the rotation-error vector (numpy or torch).

The error between a target rotation ``R_t`` and the hand's ``R`` is the rotation ``R_e = R_t Rᵀ`` (world frame) that
turns the hand onto the target. Its rotation vector ``θ · u`` (axis ``u``, angle ``θ`` in [0, π]) is computed through
the unit quaternion of ``R_e`` (Shepperd's method: the branch of the largest diagonal term, so no division by a
small number anywhere, π included) with ``θ = 2 atan2(|v|, w)``. ``θ`` is the geodesic distance on SO(3): no Euler
angle wrap-around or gimbal lock. At exactly π the axis sign is a convention (both signs are the same rotation).
"""

from __future__ import annotations

import numpy as np
import torch

from marl_arms.backend import Array, namespace


def _stack(xp, values: list, axis: int = -1) -> Array:
    return xp.stack(values, axis)


def quaternion(rotation: Array) -> Array:
    """Unit quaternion ``(w, x, y, z)`` of rotation matrices, with ``w >= 0``.

    Args:
        rotation: Proper rotation matrices. Shape: (..., 3, 3).

    Returns:
        Shape: (..., 4).
    """
    xp = namespace(rotation)
    m = rotation
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    d21, d02, d10 = m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]
    s01, s02, s12 = m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1]
    big = _stack(xp, [1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22])
    root = _sqrt_pos(big)  # 2|q_k| for each branch k
    branches = [
        _stack(xp, [root[..., 0] ** 2, d21, d02, d10]) / (2 * root[..., 0:1]),
        _stack(xp, [d21, root[..., 1] ** 2, s01, s02]) / (2 * root[..., 1:2]),
        _stack(xp, [d02, s01, root[..., 2] ** 2, s12]) / (2 * root[..., 2:3]),
        _stack(xp, [d10, s02, s12, root[..., 3] ** 2]) / (2 * root[..., 3:4]),
    ]
    pick = big.argmax(-1)
    q = branches[0]
    for k in (1, 2, 3):
        q = xp.where((pick == k)[..., None], branches[k], q)
    return xp.where(q[..., :1] < 0, -q, q)


def _sqrt_pos(x: Array) -> Array:
    """``sqrt(max(x, 1e-12))`` for numpy or torch."""
    return namespace(x).sqrt(x.clip(1e-12, None) if namespace(x) is np else x.clamp_min(1e-12))


def rotation_vector(rotation: Array) -> Array:
    """Rotation vector ``θ · u`` of rotation matrices, ``θ`` in [0, π]. Shapes: (..., 3, 3) -> (..., 3)."""
    xp = namespace(rotation)
    q = quaternion(rotation)
    w, v = q[..., :1], q[..., 1:]
    n = xp.sqrt((v * v)[..., 0:1] + (v * v)[..., 1:2] + (v * v)[..., 2:3])
    small = n < 1e-9
    safe = xp.where(small, xp.ones_like(n), n)
    scale = xp.where(small, 2.0 / xp.where(w < 0.5, xp.ones_like(w) * 0.5, w), 2.0 * xp.arctan2(n, w) / safe)
    return v * scale


def rotation_error(target: Array, hand: Array) -> Array:
    """Rotation vector of ``R_e = target · handᵀ`` (world frame): the turn that brings the hand onto the target.

    Args:
        target: Target rotations. Shape: (..., 3, 3).
        hand: Hand rotations. Shape: (..., 3, 3).

    Returns:
        ``θ · u`` with ``θ`` the geodesic angle (rad). Shape: (..., 3).
    """
    return rotation_vector(target @ (hand.swapaxes(-1, -2) if namespace(hand) is np else hand.transpose(-1, -2)))


def rotation_matrix(vector: Array) -> Array:
    """Rotation matrices of rotation vectors ``θ · u`` (Rodrigues' formula). Shapes: (..., 3) -> (..., 3, 3)."""
    xp = namespace(vector)
    theta = xp.sqrt((vector * vector)[..., 0] + (vector * vector)[..., 1] + (vector * vector)[..., 2])[..., None, None]
    x, y, z = vector[..., 0], vector[..., 1], vector[..., 2]
    zero = x * 0.0
    skew = xp.stack([xp.stack([zero, -z, y], -1), xp.stack([z, zero, -x], -1), xp.stack([-y, x, zero], -1)], -2)
    small = theta < 1e-9
    safe = xp.where(small, xp.ones_like(theta), theta)
    a = xp.where(small, xp.ones_like(theta), xp.sin(safe) / safe)
    b = xp.where(small, xp.ones_like(theta) * 0.5, (1.0 - xp.cos(safe)) / (safe * safe))
    eye = np.eye(3) if xp is np else torch.eye(3, dtype=vector.dtype, device=vector.device)
    return eye + a * skew + b * (skew @ skew)
