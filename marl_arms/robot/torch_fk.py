"""Forward kinematics of both arms batched in torch, xyz first and the batch last: the batched env's hot path.

Equal to :func:`marl_arms.robot.kinematics.forward_kinematics` (``tests/envs/test_batched_env.py``); built from
elementwise torch ops only, so ``torch.compile`` fuses a whole chain into a few kernels.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from marl_arms.robot.kinematics import DH_A, DH_ALPHA, DH_D, DH_THETA_OFFSET, NUM_JOINTS


def _exact(value: float) -> float:
    """Rounds cos/sin of Table 1's right angles (e.g. ``cos(pi/2) = 6e-17``) to exact 0 so their terms drop out."""
    return 0.0 if abs(value) < 1e-12 else float(value)


def _combine(wa: float, a: torch.Tensor, wb: float, b: torch.Tensor) -> torch.Tensor:
    """``wa a + wb b``, skipping zero weights and unit multiplications."""
    terms = [v if w == 1.0 else -v if w == -1.0 else w * v for w, v in ((wa, a), (wb, b)) if w]
    return terms[0] if len(terms) == 1 else terms[0] + terms[1]


class TorchDualArmFK:
    """Fused forward kinematics of both arms, xyz first and the batch last (elementwise torch ops only).

    With ``P_k = P_{k-1} R_z(θ_k) T_z(d_k) T_x(a_k) R_x(α_k)`` only two columns rotate by ``θ_k`` and the origin moves
    by ``a_k x + d_k z``, so a joint costs a few elementwise operations instead of a 4x4 product. Equal to
    :func:`marl_arms.robot.kinematics.forward_kinematics` (tested).

    Args:
        base_poses: Base pose of each arm in the world. Shape: (2, 4, 4).
        dtype: Floating dtype of the results.
        device: Torch device.
    """

    def __init__(self, base_poses: np.ndarray, dtype: torch.dtype, device: torch.device) -> None:
        base = torch.as_tensor(base_poses, dtype=dtype, device=device)
        self._base_cols = [base[:, :3, k].T[:, :, None].contiguous() for k in range(4)]  # x, y, z, origin: (3, 2, 1)
        self._offset = torch.as_tensor(DH_THETA_OFFSET, dtype=dtype, device=device)
        self._joints = [(_exact(DH_D[i]), _exact(DH_A[i]), _exact(math.cos(DH_ALPHA[i])), _exact(math.sin(DH_ALPHA[i])))
                        for i in range(NUM_JOINTS)]

    def origins(self, q: torch.Tensor) -> list[torch.Tensor]:
        """World origins of frames 0..7.

        Args:
            q: Joint angles of both arms (rad). Shape: (B, 2, 7).

        Returns:
            Eight tensors of shape (3, 2, B) (xyz, arm, batch).
        """
        return self.origins_joint_first(q.permute(2, 1, 0))

    def hand_rotation(self, q: torch.Tensor) -> torch.Tensor:
        """World rotation of each hand (frame 7).

        Args:
            q: Joint angles of both arms (rad). Shape: (B, 2, 7).

        Returns:
            Shape: (B, 2, 3, 3).
        """
        _, _, columns = self._chain(q.permute(2, 1, 0))
        return torch.stack([v.expand(3, 2, q.shape[0]) for v in columns], 1).permute(3, 2, 0, 1)

    def jacobian(self, q: torch.Tensor) -> torch.Tensor:
        """World geometric Jacobian of each hand (:func:`marl_arms.control.ik.geometric_jacobian`, from the same
        recursion as :meth:`origins`).

        Args:
            q: Joint angles of both arms (rad). Shape: (B, 2, 7).

        Returns:
            Shape: (B, 2, 6, 7).
        """
        origins, axes, _ = self._chain(q.permute(2, 1, 0))
        full = lambda vs: torch.stack([v.expand(3, 2, q.shape[0]) for v in vs], 1)  # noqa: E731 - (3, k, 2, B)
        axis, lever = full(axes), origins[-1][:, None] - full(origins[:-1])
        return torch.cat([torch.linalg.cross(axis, lever, dim=0), axis], 0).permute(3, 2, 0, 1)

    def origins_joint_first(self, q: torch.Tensor) -> list[torch.Tensor]:
        """:meth:`origins` for joint angles laid out joint first. ``q``: (7, 2, B); returns eight (3, 2, B)."""
        return [v.expand(3, 2, q.shape[-1]) for v in self._chain(q)[0]]

    def _chain(self, q: torch.Tensor) -> tuple[list[torch.Tensor], list[torch.Tensor], tuple[torch.Tensor, ...]]:
        """The recursion along the chain for joint-first ``q`` (7, 2, B): the origins of frames 0..7, the joint axes
        z_0..z_6 and the columns (x, y, z) of frame 7, each (3, 2, B) or broadcastable to it."""
        theta = (q + self._offset[:, None, None]).contiguous()  # (7, 2, B)
        cos, sin = theta.cos(), theta.sin()
        x, y, z, p = self._base_cols
        origins, axes = [p], []
        for i, (d, a, ca, sa) in enumerate(self._joints):
            axes.append(z)
            c, s = cos[i], sin[i]
            xr, yr = x * c + y * s, y * c - x * s  # columns after R_z(θ)
            if a:
                p = p + a * xr
            if d:
                p = p + d * z
            x, y, z = xr, _combine(ca, yr, sa, z), _combine(ca, z, -sa, yr)  # columns after R_x(α)
            origins.append(p)
        return origins, axes, (x, y, z)
