"""Allocation-free forward kinematics of both arms in the world, the ParallelEnv's hot path (numba).

Each joint transform is affine in ``cos q_i`` and ``sin q_i`` once Table 1's θ offsets are folded in:
``A_i(q_i) = K_i + cos(q_i) C_i + sin(q_i) S_i`` with constant 4x4 matrices. One compiled loop writes
``world T_k = B · A_1 ··· A_k`` (``B`` the base pose) and the capsule poses coal needs into reused
buffers (numpy's per-call overhead made the same work 15 µs). ``tests/robot/test_kinematics.py`` proves it equal to
:func:`marl_arms.robot.kinematics.forward_kinematics`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from marl_arms.robot.kinematics import DH_A, DH_ALPHA, DH_D, DH_THETA_OFFSET, NUM_JOINTS


def joint_coefficients() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(K, C, S)`` with ``A_i(q) = K_i + cos(q) C_i + sin(q) S_i``. Each of shape (7, 4, 4)."""
    k, c, s = (np.zeros((NUM_JOINTS, 4, 4)) for _ in range(3))
    for i in range(NUM_JOINTS):
        ca, sa = math.cos(DH_ALPHA[i]), math.sin(DH_ALPHA[i])
        m_cos, m_sin = np.zeros((4, 4)), np.zeros((4, 4))  # coefficients of cos θ and sin θ
        m_cos[0, 0], m_cos[1, 1], m_cos[1, 2], m_cos[0, 3] = 1.0, ca, -sa, DH_A[i]
        m_sin[1, 0], m_sin[0, 1], m_sin[0, 2], m_sin[1, 3] = 1.0, -ca, sa, DH_A[i]
        k[i, 2, 1], k[i, 2, 2], k[i, 2, 3], k[i, 3, 3] = sa, ca, DH_D[i], 1.0
        co, so = math.cos(DH_THETA_OFFSET[i]), math.sin(DH_THETA_OFFSET[i])
        # cos(o + q) = co cos q - so sin q ;  sin(o + q) = so cos q + co sin q
        c[i] = co * m_cos + so * m_sin
        s[i] = co * m_sin - so * m_cos
    return k, c, s


@numba.njit(cache=True, fastmath=False)
def _fk_kernel(q, k, c, s, frames, rotations, centres):  # pragma: no cover - compiled
    for arm in range(q.shape[0]):
        for j in range(q.shape[1]):
            cq, sq = math.cos(q[arm, j]), math.sin(q[arm, j])
            for r in range(4):
                for col in range(4):
                    acc = 0.0
                    for m in range(4):
                        a = k[arm, j, m, col] + cq * c[arm, j, m, col] + sq * s[arm, j, m, col]
                        acc += frames[arm, j, r, m] * a
                    frames[arm, j + 1, r, col] = acc
        for r in range(3):
            for col in range(3):
                rotations[arm, 0, r, col] = frames[arm, 2, r, col]
                rotations[arm, 1, r, col] = frames[arm, 4, r, col]
            rotations[arm, 2, r, 0] = frames[arm, 7, r, 1]  # hand axis x_7 -> capsule z; (y, z, x) is proper
            rotations[arm, 2, r, 1] = frames[arm, 7, r, 2]
            rotations[arm, 2, r, 2] = frames[arm, 7, r, 0]
            centres[arm, 0, r] = 0.5 * (frames[arm, 2, r, 3] + frames[arm, 3, r, 3])
            centres[arm, 1, r] = 0.5 * (frames[arm, 4, r, 3] + frames[arm, 5, r, 3])
            centres[arm, 2, r] = 0.5 * (frames[arm, 6, r, 3] + frames[arm, 7, r, 3])


class DualArmFK:
    """World frames and capsule poses of both arms, written into reused buffers.

    Args:
        base_poses: Base pose of each arm in the world. Shape: (2, 4, 4).
    """

    def __init__(self, base_poses: np.ndarray) -> None:
        k, c, s = (np.ascontiguousarray(np.repeat(m[None], 2, axis=0)) for m in joint_coefficients())
        self._coeffs = (k, c, s)
        self.frames = np.zeros((2, NUM_JOINTS + 1, 4, 4))
        """World transforms of frames 0..7 of both arms after the last :meth:`update`. Shape: (2, 8, 4, 4)."""
        self.frames[:, 0] = base_poses
        self.rotations = np.zeros((2, 3, 3, 3))
        """Capsule rotations (arm, link): the capsule axis is the third column. Shape: (2, 3, 3, 3)."""
        self.centres = np.zeros((2, 3, 3))
        """Capsule centres (arm, link, xyz). Shape: (2, 3, 3)."""

    def update(self, q: np.ndarray) -> np.ndarray:
        """Computes frames and capsule poses for joint angles ``q`` (rad, shape (2, 7)). Returns :attr:`frames`."""
        _fk_kernel(q, *self._coeffs, self.frames, self.rotations, self.centres)
        return self.frames
