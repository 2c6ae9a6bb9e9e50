"""The global state and the agents' observations of N envs in torch, in :mod:`marl_arms.envs.layout_spec`'s layout.

The batched env keeps its tensors with the batch last (joint or xyz first); :class:`BatchedObserver` stacks them into
the state with the feature axis first, ``(S, N)``, and maps that onto the observations ``(N, 2, O)``, as
:class:`marl_arms.envs.simulator.DualArmSim` does for one env.
"""

from __future__ import annotations

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs.layout_spec import (
    AFFINE_OBS_DIM,
    CLEARANCE_SLOT,
    ERROR_SLOT,
    FINE_ORIENT_RADIUS,
    JOINT_MOTION_SLOTS,
    POSE_SLOTS,
    STATE_DIM,
    fine_error,
    joint_motion_slots,
    near_contact,
    observation_map,
)
from marl_arms.robot.kinematics import NUM_JOINTS
from marl_arms.robot.orientation import rotation_error


class BatchedObserver:
    """Builds the state and the observations of N envs from their batch-last tensors.

    Args:
        config: The env config (``max_steps``, ``collision_threshold``, ``target``, ``observe_joint_motion``).
        base_poses: Base pose of each arm in the world. Shape: (2, 4, 4).
        dtype: Floating dtype of the env.
        device: Torch device of the env.
    """

    def __init__(self, config: EnvConfig, base_poses: np.ndarray, dtype: torch.dtype, device: torch.device) -> None:
        kw = {"dtype": dtype, "device": device}
        matrix, offset = observation_map(base_poses)
        self._matrix = torch.as_tensor(matrix.reshape(2 * AFFINE_OBS_DIM, -1), **kw)  # (68, 37)
        self._offset = torch.as_tensor(offset.reshape(-1, 1), **kw)  # (68, 1)
        self._base_rot = torch.as_tensor(base_poses[:, :3, :3], **kw)  # (2, 3, 3)
        self._threshold, self._max_steps, self._dtype = config.collision_threshold, config.max_steps, dtype
        self._pose = config.target == "pose"
        self._motion_start = joint_motion_slots(config)[1] if config.observe_joint_motion else None

    def state(self, q: torch.Tensor, t: torch.Tensor, target: torch.Tensor, ee: torch.Tensor,
              clearance: torch.Tensor, separation: torch.Tensor, rotation_target: torch.Tensor | None = None,
              hand_rot: torch.Tensor | None = None, joint_velocity: torch.Tensor | None = None) -> torch.Tensor:
        """The global state with the feature axis first.

        Args:
            q: Joint angles, joint first. Shape: (7, 2, N).
            t: Steps taken. Shape: (N,).
            target: Next step's targets, xyz first. Shape: (3, 2, N).
            ee: End effectors, xyz first. Shape: (3, 2, N).
            clearance: Inter-arm clearance. Shape: (N,).
            separation: Separation direction, arm 0 -> arm 1. Shape: (3, N).
            rotation_target: (pose) Next step's target rotations (world). Shape: (N, 2, 3, 3).
            hand_rot: (pose) The hands' rotations (world). Shape: (N, 2, 3, 3).
            joint_velocity: (joint motion) Joint velocities over the last step, joint first. Shape: (7, 2, N).

        Returns:
            Shape: (S, N), S = :func:`~marl_arms.envs.layout_spec.state_dim`.
        """
        n = q.shape[-1]
        rows = lambda v: v.permute(1, 0, 2).reshape(-1, n)  # noqa: E731 - (k, 2, N) -> (2k, N), arm-major
        time_left = 1.0 - t.to(self._dtype) / self._max_steps
        parts = [rows(q), rows(target), rows(ee), rows(target - ee), clearance[None], time_left[None], separation]
        if rotation_target is not None:  # both arms' rotation errors to the next step's target, arm-major: (6, N)
            parts.append(rotation_error(rotation_target, hand_rot).reshape(n, 6).T)
        if joint_velocity is not None:  # arm-major: (14, N)
            parts.append(rows(joint_velocity))
        return torch.cat(parts, 0)

    def observations(self, s: torch.Tensor) -> torch.Tensor:
        """The agents' observations of the state ``s`` (S, N): an affine map of the state, the fine error, the
        near-contact clearance, (pose) the own rotation error and (joint motion) the own, then the other arm's joint
        velocities. Shape: (N, 2, O), O = :func:`~marl_arms.envs.layout_spec.observation_dim`."""
        n = s.shape[-1]
        affine = (self._matrix @ s[:STATE_DIM] + self._offset).T.reshape(n, 2, AFFINE_OBS_DIM)
        contact = near_contact(affine[..., CLEARANCE_SLOT:CLEARANCE_SLOT + 1], self._threshold)
        parts = [affine, fine_error(affine[..., ERROR_SLOT:ERROR_SLOT + 3]), contact]
        if self._pose:  # own rotation error in the own base frame, then magnified
            local = self._to_base(s[STATE_DIM:STATE_DIM + POSE_SLOTS])
            parts += [local, fine_error(local, FINE_ORIENT_RADIUS)]
        if self._motion_start is not None:  # own joints' velocities, then the other arm's
            start = self._motion_start
            velocity = s[start:start + JOINT_MOTION_SLOTS].T.reshape(n, 2, NUM_JOINTS)
            parts.append(torch.cat([velocity, velocity.flip(1)], -1))
        return torch.cat(parts, -1)

    def _to_base(self, world: torch.Tensor) -> torch.Tensor:
        """Each arm's world direction (arm-major rows, shape (6, N)) in its own base frame. Shape: (N, 2, 3)."""
        return (self._base_rot.transpose(-1, -2) @ world.T.reshape(-1, 2, 3, 1))[..., 0]
