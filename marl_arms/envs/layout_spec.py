"""The observation and state layouts, shared by the numpy simulator and the batched torch env.

The env card (:mod:`marl_arms.envs.parallel_env`) tables every slot. This module is their single source: the slot
constants, the lengths of an observation and of the state for a config, the affine map that turns the global state
into each agent's first :data:`AFFINE_OBS_DIM` observation slots, and the two magnifiers (:func:`fine_error`,
:func:`near_contact`) that fill the next four. :class:`marl_arms.envs.simulator.DualArmSim` (numpy, compiled with
numba) and :class:`marl_arms.envs.batched_observations.BatchedObserver` (torch) both assemble this layout.

State slots (world frame): joints of arm 0, arm 1; targets; end effectors; errors target - end effector (arm 0's
three, then arm 1's, each); clearance; share of the episode left; separation direction from arm 0 to arm 1; then
(``target: pose``) both rotation errors; then (``observe_joint_motion``) both arms' joint velocities; then (with
``obstacles``) :data:`OBSTACLE_STATE_SLOTS` per obstacle slot and the two arms' obstacle clearances. An observation
ends, with obstacles, in :data:`OBSTACLE_OBS_SLOTS` per obstacle, nearest first. Without obstacles no slot is added.
"""

from __future__ import annotations

import numpy as np

from marl_arms.backend import Array
from marl_arms.config import EnvConfig

STATE_JOINTS, STATE_TARGETS, STATE_HANDS, STATE_ERRORS = 0, 14, 20, 26
"""First state slot of both arms' joint angles, targets, end effectors and errors (arm 0's, then arm 1's)."""
STATE_CLEARANCE, STATE_TIME_LEFT, STATE_SEPARATION = 32, 33, 34
"""State slot of the clearance, of the share of the episode left, and the first of the separation direction."""
STATE_DIM = 37
"""Length of the default state (no pose or joint-motion slots)."""
AFFINE_OBS_DIM = 34
"""Observation slots that are an affine map of the state (see :func:`observation_map`)."""
OBS_DIM = 38
"""Length of the default observation: the affine slots, the fine error (3) and the near-contact clearance (1)."""
FINE_ERROR_RADIUS = 0.01
"""Radius of the magnified own error (m): observation slots 34-36 hold ``e / max(|e|, r)``."""
NEAR_CONTACT_SCALE = 0.02
"""Width of the magnified clearance (m): observation slot 37 holds ``clip((clearance - D) / w, -1, 1)``."""
POSE_SLOTS = 6
"""Extra slots of ``target: pose``: the observation's 38-43 (own rotation error in the own base frame, then magnified),
the state's 37-42 (both arms' rotation errors, world frame)."""
FINE_ORIENT_RADIUS = 0.05
"""Radius of the magnified rotation error (rad): observation slots 41-43 hold ``e / max(|e|, r)``."""
JOINT_MOTION_SLOTS = 14
"""Extra slots of ``observe_joint_motion``, after the pose slots: the observation's own then the other arm's joint
velocities over the last step (rad/s), the state's arm 0's then arm 1's."""
OBSTACLE_STATE_SLOTS = 10
"""State slots per obstacle slot (world frame, slot order: static, then moving): axis start (3), axis end (3; a
sphere's centre twice), radius (1), velocity (3; zero for a static one). After them: arm 0's and arm 1's clearance to
the obstacles (2), the minimum over its links and every obstacle."""
OBSTACLE_OBS_SLOTS = 14
"""Observation slots per obstacle, the obstacles sorted by their clearance to the own arm (nearest first), in the
own base frame: axis start (3), axis end (3), radius (1), velocity (3), the vector from the own arm's nearest link
surface point to the obstacle's nearest surface point (3) and that clearance (1, signed)."""

POSITION_SLOTS = (14, 17, 20, 26)
"""First index of each 3-D point of an observation (targets, own and other end effector)."""
ERROR_SLOT = 23
"""First index of the own error target - end effector in an observation."""
VECTOR_SLOTS = (ERROR_SLOT,)
"""First index of each 3-D direction of an observation (the own error)."""
CLEARANCE_SLOT = 29
"""Index of the signed inter-arm clearance in an observation."""
SEPARATION_SLOT = 31
"""First index of the separation direction; the state holds it from arm 0 to arm 1, so arm 1 sees it reversed."""


def joint_motion_slots(config: EnvConfig) -> tuple[int, int]:
    """Where the ``observe_joint_motion`` slots start: ``(in the observation, in the state)``."""
    pose = POSE_SLOTS if config.target == "pose" else 0
    return OBS_DIM + pose, STATE_DIM + pose


def obstacle_slots(config: EnvConfig) -> tuple[int, int]:
    """Where the obstacle slots start: ``(in the observation, in the state)``."""
    motion = JOINT_MOTION_SLOTS if config.observe_joint_motion else 0
    obs, state = joint_motion_slots(config)
    return obs + motion, state + motion


def observation_dim(config: EnvConfig) -> int:
    """Length of an agent's observation: 38, plus 6 with ``target: pose``, plus 14 with ``observe_joint_motion``,
    plus 14 per obstacle."""
    return obstacle_slots(config)[0] + OBSTACLE_OBS_SLOTS * config.num_obstacles


def state_dim(config: EnvConfig) -> int:
    """Length of the global state: 37, plus 6 with ``target: pose``, plus 14 with ``observe_joint_motion``, plus 10
    per obstacle and 2 with obstacles."""
    n = config.num_obstacles
    return obstacle_slots(config)[1] + OBSTACLE_STATE_SLOTS * n + (2 if n else 0)


def obstacles_from_state(state: Array, config: EnvConfig) -> tuple[Array, Array, Array, Array]:
    """The obstacles as the state describes them (numpy or torch; views where the backend allows).

    Args:
        state: Global states. Shape: (..., :func:`state_dim`).
        config: The env config (with obstacles).

    Returns:
        ``(starts (..., n, 3), ends (..., n, 3), radii (..., n), velocities (..., n, 3))`` in the world frame.
    """
    n, start = config.num_obstacles, obstacle_slots(config)[1]
    block = state[..., start:start + OBSTACLE_STATE_SLOTS * n].reshape(*state.shape[:-1], n, OBSTACLE_STATE_SLOTS)
    return block[..., 0:3], block[..., 3:6], block[..., 6], block[..., 7:10]


def _observation_index() -> np.ndarray:
    """Where each affine observation slot of each agent is read from the state vector. Shape: (2, 34)."""
    index = np.zeros((2, AFFINE_OBS_DIM), dtype=np.int64)
    for i, j in ((0, 1), (1, 0)):
        index[i] = np.concatenate([
            np.arange(7) + STATE_JOINTS + 7 * i, np.arange(7) + STATE_JOINTS + 7 * j,  # joints
            np.arange(3) + STATE_TARGETS + 3 * i, np.arange(3) + STATE_TARGETS + 3 * j,  # targets
            np.arange(3) + STATE_HANDS + 3 * i, np.arange(3) + STATE_ERRORS + 3 * i,  # own end effector, own error
            np.arange(3) + STATE_HANDS + 3 * j, [STATE_CLEARANCE, STATE_TIME_LEFT],  # other end effector, ...
            np.arange(3) + STATE_SEPARATION,  # separation direction (towards the other arm)
        ])
    return index


OBSERVATION_INDEX = _observation_index()
"""Where agent i's observation slots come from in the global state (world frame): ``state[OBSERVATION_INDEX[i]]``."""


def observation_map(base_poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Agent observations as an affine map of the global state: ``obs[i] = matrix[i] @ state + offset[i]``.

    The map gathers :data:`OBSERVATION_INDEX` and expresses every point and direction in arm i's own base frame
    (``R_i^T (p - t_i)`` and ``R_i^T e``), so that reaching looks the same to both arms whatever the layout; the
    separation direction is turned to point from arm i towards the other arm.

    Args:
        base_poses: Base poses of the two arms in the world. Shape: (2, 4, 4).

    Returns:
        ``(matrix, offset)``. Shapes: (2, 34, 37), (2, 34).
    """
    matrix, offset = np.zeros((2, AFFINE_OBS_DIM, STATE_DIM)), np.zeros((2, AFFINE_OBS_DIM))
    for i in range(2):
        matrix[i, np.arange(AFFINE_OBS_DIM), OBSERVATION_INDEX[i]] = 1.0
        rot_t = base_poses[i, :3, :3].T
        for slot in POSITION_SLOTS + VECTOR_SLOTS:
            rows = slice(slot, slot + 3)
            matrix[i, rows] = 0.0
            matrix[i, rows][:, OBSERVATION_INDEX[i, rows]] = rot_t  # a view: rows of slot, columns of its source
            if slot in POSITION_SLOTS:
                offset[i, rows] = -rot_t @ base_poses[i, :3, 3]
        rows = slice(SEPARATION_SLOT, SEPARATION_SLOT + 3)  # towards the other arm
        matrix[i, rows] = 0.0
        matrix[i, rows][:, OBSERVATION_INDEX[i, rows]] = rot_t if i == 0 else -rot_t
    return matrix, offset


def fine_error(error: Array, radius: float = FINE_ERROR_RADIUS) -> Array:
    """The own error magnified near the target: ``e / max(|e|, radius)`` — ``e / radius`` within ``radius`` of the
    target, the unit direction beyond (numpy or torch). Keeps millimetres visible after observation normalisation.

    Args:
        error: Error vectors target - end effector (m). Shape: (..., 3).

    Returns:
        Shape: (..., 3), entries in [-1, 1].
    """
    norm = ((error * error).sum(-1) ** 0.5)[..., None]
    return error / norm.clip(min=radius)


def near_contact(clearance: Array, threshold: float, scale: float = NEAR_CONTACT_SCALE) -> Array:
    """The clearance magnified near the collision threshold: ``clip((clearance - D) / scale, -1, 1)`` (numpy or
    torch): -1 at ``scale`` inside D, 0 at D, 1 from ``scale`` beyond D on. Keeps millimetres of clearance visible
    after observation normalisation, where the raw clearance (spread over decimetres) hides them.

    Args:
        clearance: Signed inter-arm clearance (m). Shape: (...,).
        threshold: The collision threshold D (m).
        scale: Width of the linear zone (m).

    Returns:
        Shape: (...,), entries in [-1, 1].
    """
    return ((clearance - threshold) / scale).clip(-1.0, 1.0)
