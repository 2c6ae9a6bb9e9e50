"""End effectors and capsule distances of both arms for a batch of configurations, torch or coal backend.

:class:`DualArmGeometry` is what the batched env, its episode sampler, its in-the-loop shield and the evaluation-time
:class:`marl_arms.safety.filter.SafetyFilter` measure with. Backends:

=========  ===========================================================================================
``torch``  closed-form capsule distances of :mod:`marl_arms.robot.segment_distance` (the accelerator)
``coal``   coal's per-pair functors in a loop over the batch after vectorised FK (the reference)
=========  ===========================================================================================
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import torch

from marl_arms.robot.collision import AXIS_CONTACT, SELF_PAIRS, CoalCollisionChecker, capsule_poses
from marl_arms.robot.kinematics import forward_kinematics
from marl_arms.robot.segment_distance import segment_distance_xyz_first, segment_gap_xyz_first
from marl_arms.robot.torch_fk import TorchDualArmFK

if TYPE_CHECKING:  # the robot model sits below the env config
    from marl_arms.config import EnvConfig

COLLISION_BACKENDS = ("torch", "coal")


def check_backend(backend: str) -> None:
    """Raises ``ValueError`` unless ``backend`` is one of :data:`COLLISION_BACKENDS`."""
    if backend not in COLLISION_BACKENDS:
        raise ValueError(f"collision_backend must be one of {list(COLLISION_BACKENDS)}, got {backend!r}")


class DualArmGeometry:
    """FK and signed distances of both arms (see the module docstring).

    Args:
        base_poses: Base pose of each arm in the world. Shape: (2, 4, 4).
        link_radii: Capsule radius of each link (upper arm, forearm, hand) (m).
        dtype: Floating dtype of the results.
        device: Torch device.
        backend: ``torch`` or ``coal``.
    """

    def __init__(self, base_poses: np.ndarray, link_radii: Sequence[float], dtype: torch.dtype = torch.float64,
                 device: str | torch.device = "cpu", backend: str = "torch") -> None:
        check_backend(backend)
        self.base_poses, self.dtype, self.device, self.backend = base_poses, dtype, torch.device(device), backend
        self.fk = TorchDualArmFK(base_poses, dtype, self.device)
        radii = torch.as_tensor(link_radii, dtype=dtype, device=self.device)
        self._inter_radii = (radii[:, None] + radii[None, :])[..., None]  # (3, 3, 1)
        (i, j), = SELF_PAIRS
        self._self_radii = radii[i] + radii[j]
        self._checker = CoalCollisionChecker(link_radii) if backend == "coal" else None

    @classmethod
    def from_config(cls, config: EnvConfig, dtype: torch.dtype = torch.float64, device: str | torch.device = "cpu",
                    backend: str = "torch") -> DualArmGeometry:
        """The geometry of ``config``'s layout and link radii."""
        return cls(config.resolved_base_poses(), config.link_radii, dtype, device, backend)

    def __call__(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """End effectors and distances of configurations.

        Args:
            q: Joint angles (rad). Shape: (B, 2, 7).

        Returns:
            ``(ee_pos (B, 2, 3), clearance (B,), self_distance (B, 2))``.
        """
        ee, clearance, self_d, _ = self.joint_first(q.permute(2, 1, 0))
        return ee.permute(2, 1, 0), clearance, self_d.T

    def joint_first(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`__call__` joint/xyz first, with the separation direction.

        Args:
            q: Joint angles, joint first. Shape: (7, 2, B).

        Returns:
            ``(ee (3, 2, B), clearance (B,), self distance (2, B), separation direction (3, B))``; the direction is
            the unit vector from arm 0's closest link point to arm 1's (zero where the two link axes meet).
        """
        if self._checker is not None:
            ee, clearance, self_d, separation = self._coal(q.permute(2, 1, 0))
            return ee.permute(2, 1, 0), clearance, self_d.T, separation.T
        return self._torch(q)

    def _torch(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`joint_first` with the closed-form capsule kernels. ``q``: (7, 2, B)."""
        o = self.fk.origins_joint_first(q)
        starts, ends = torch.stack([o[2], o[4], o[6]], 2), torch.stack([o[3], o[5], o[7]], 2)  # (3, arm, link, B)
        # arm-0 link i against arm-1 link j by broadcasting: (3, 3, 1, B) with (3, 1, 3, B) -> (3, 3, 3, B)
        gap = segment_gap_xyz_first(starts[:, 0, :, None], ends[:, 0, :, None], starts[:, 1, None], ends[:, 1, None])
        gap = gap.flatten(1, 2)  # (3, 9, B): arm 0's closest point minus arm 1's
        axis = (gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2]).sqrt()  # (9, B)
        clearance, k = (axis - self._inter_radii.flatten(0, 1)).min(0)
        best = torch.gather(gap, 1, k[None, None].expand(3, 1, -1))[:, 0]  # (3, B)
        norm = torch.gather(axis, 0, k[None])
        separation = torch.where(norm > AXIS_CONTACT, -best / norm.clamp_min(AXIS_CONTACT), 0.0)
        (i, j), = SELF_PAIRS
        own = segment_distance_xyz_first(starts[:, :, i], ends[:, :, i], starts[:, :, j], ends[:, :, j])  # (2, B)
        return o[7], clearance, own - self._self_radii, separation

    def _coal(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Coal's distances, batch first: ``q`` (B, 2, 7) -> ee (B, 2, 3), clearance (B,), self distance (B, 2),
        separation direction (B, 3)."""
        frames = forward_kinematics(q.detach().to("cpu", torch.float64), torch.as_tensor(self.base_poses)).numpy()
        rotations, centres = capsule_poses(frames)  # vectorised over all links: (B, 2, 3, 3, 3), (B, 2, 3, 3)
        out = np.empty((len(q), 6))
        for k in range(len(q)):
            self._checker.set_poses(rotations[k], centres[k])
            clearance, s0, s1, direction = self._checker.clearance_self_and_direction()
            out[k, :3], out[k, 3:] = (clearance, s0, s1), direction
        out_t = torch.as_tensor(out, dtype=self.dtype, device=self.device)
        ee = torch.as_tensor(frames[:, :, -1, :3, 3], dtype=self.dtype, device=self.device)
        return ee, out_t[:, 0], out_t[:, 1:3], out_t[:, 3:]
