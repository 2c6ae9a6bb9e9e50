"""Base poses of the two arms in the world (x forward, y left, z up; metres).

The arm's base frame (Table 1) has ``x_0`` along the hanging upper arm, ``y_0`` along the forearm at ``q = 0`` and
``z_0`` lateral (joint 2's positive range swings the arm towards ``+z_0``). The right arm (``arm_0``) gets ``x_0`` down,
``y_0`` forward and ``z_0`` outward (``-y``); the left arm (``arm_1``) is the right one turned 180° about the vertical,
a proper rotation (det +1), so coal and every rotation formula stay valid. Both shoulders are then turned inward
about the vertical by ``yaw`` so that the work areas intersect. The left arm is thus not the right one's mirror image
and the two work areas differ: in the default layout the right arm's reach targets lie past the mid-plane, in the
space the arms share, far more often than the left arm's (:func:`marl_arms.evaluation.layout_stats.target_sides`;
the shares are in docs/environment.md).
"""

from __future__ import annotations

import math

import numpy as np

RIGHT_ARM_ROTATION = np.column_stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
"""World axes of the right arm's base frame at zero yaw: columns x_0, y_0, z_0."""


def rot_z(angle: float) -> np.ndarray:
    """Rotation about the world vertical. Shape: (3, 3)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def torso_base_poses(shoulder_separation: float, shoulder_yaw_deg: float, shoulder_height: float) -> np.ndarray:
    """Base poses of a two-armed torso.

    Args:
        shoulder_separation: Distance between the two shoulder centres (m).
        shoulder_yaw_deg: Inward turn of each shoulder about the vertical (degrees).
        shoulder_height: Height of the shoulders above the world origin (m).

    Returns:
        ``[arm_0 (right), arm_1 (left)]`` homogeneous base poses. Shape: (2, 4, 4).
    """
    yaw = math.radians(shoulder_yaw_deg)
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[0, :3, :3] = rot_z(yaw) @ RIGHT_ARM_ROTATION
    poses[1, :3, :3] = rot_z(math.pi - yaw) @ RIGHT_ARM_ROTATION
    poses[0, :3, 3] = [0.0, -shoulder_separation / 2, shoulder_height]
    poses[1, :3, 3] = [0.0, shoulder_separation / 2, shoulder_height]
    return poses
