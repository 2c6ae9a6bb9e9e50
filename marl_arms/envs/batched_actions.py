"""The batched env's action semantics: validation, and actions to joint angles (``delta``, ``absolute``, ``task``).

The same semantics as :meth:`marl_arms.envs.simulator.DualArmSim.next_q`: actions are clipped to [-1, 1]; ``delta``
moves ``q + a · max_joint_speed · dt``, ``absolute`` maps ``a`` linearly onto Table 1's range, ``task`` is first
turned into the ``delta`` action it asks for (:mod:`marl_arms.control.task_space`); the result is clipped to the
joint limits. Joint angles are laid out joint first, ``(7, 2, N)``, as the env keeps them.
"""

from __future__ import annotations

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.task_space import jacobian_map, joint_step_of
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, NUM_JOINTS
from marl_arms.robot.torch_fk import TorchDualArmFK


class ActionMap:
    """Actions of N envs to their next joint angles, and joint angles back to actions.

    Args:
        config: The env config (``action_mode``, ``max_joint_speed``, ``dt``, and the task-space settings).
        num_envs: Number of environments N.
        fk: The env's forward kinematics (the Jacobians of ``task`` actions).
        dtype: Floating dtype of the env.
        device: Torch device of the env.
    """

    def __init__(self, config: EnvConfig, num_envs: int, fk: TorchDualArmFK, dtype: torch.dtype,
                 device: torch.device) -> None:
        kw = {"dtype": dtype, "device": device}
        self.config, self.num_envs, self.fk, self.dtype, self.device = config, num_envs, fk, dtype, device
        self.lo, self.hi = (torch.as_tensor(v, **kw)[:, None, None] for v in (JOINT_LOWER, JOINT_UPPER))  # (7, 1, 1)
        self.mid, self.half = 0.5 * (self.hi + self.lo), 0.5 * (self.hi - self.lo)
        self.scale = config.max_joint_speed * config.dt
        """The joint step of a full ``delta`` action (rad)."""
        self.joint_mode = "delta" if config.action_mode == "task" else config.action_mode
        """How the joint update reads the (task-space actions' equivalent) joint actions: ``delta`` or ``absolute``."""
        self.task_mode = config.action_mode == "task"
        self.base_rot = torch.as_tensor(config.resolved_base_poses()[:, :3, :3], **kw)  # (2, 3, 3)

    def check(self, actions: torch.Tensor | np.ndarray) -> torch.Tensor:
        """Validates actions and returns them on the env's device and dtype.

        Args:
            actions: Float actions in [-1, 1]. Shape: (N, 2, 7).

        Raises:
            ValueError: naming the bad value and what is allowed.
        """
        shape = (self.num_envs, 2, NUM_JOINTS)
        if not isinstance(actions, (torch.Tensor, np.ndarray)):
            raise ValueError(f"actions must be a torch.Tensor of shape {shape}, got {type(actions).__name__}")
        a = torch.as_tensor(actions)
        if tuple(a.shape) != shape:
            raise ValueError(f"actions must have shape {shape} (envs, arms, joints), got shape {tuple(a.shape)}")
        if not a.is_floating_point():
            raise ValueError(f"actions must be a float tensor (values in [-1, 1]), got dtype {a.dtype}")
        a = a.to(self.device, self.dtype)
        if not bool(torch.isfinite(a).all()):
            env, arm = (int(v) for v in torch.nonzero(~torch.isfinite(a).all(-1))[0])
            raise ValueError(f"actions must be finite (allowed range [-1, 1]); env {env}, arm {arm} got "
                             f"{a[env, arm].tolist()}")
        return a

    def next_q(self, q: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Joint angles after validated joint-space actions, clipped to the limits, and the number of clipped joints.

        Args:
            q: Joint angles now, joint first. Shape: (7, 2, N).
            actions: Validated ``delta`` or ``absolute`` actions. Shape: (N, 2, 7).

        Returns:
            ``(q, clipped)``, joint first: shapes (7, 2, N) and (2, N).
        """
        a = actions.permute(2, 1, 0).clamp(-1.0, 1.0).contiguous()
        if self.joint_mode == "delta":
            raw = q + a * self.scale
        else:
            raw = self.mid + a * self.half
        q_next = torch.minimum(torch.maximum(raw, self.lo), self.hi)
        return q_next, (q_next != raw).sum(0)

    def as_actions(self, q: torch.Tensor, q_next: torch.Tensor) -> torch.Tensor:
        """The joint-space actions that step ``q`` to ``q_next`` (batch first, shapes (N, 2, 7)); may leave [-1, 1]."""
        if self.joint_mode == "delta":
            return (q_next - q) / self.scale
        return (q_next - self.mid.flatten()) / self.half.flatten()

    def task_matrix(self, q: torch.Tensor) -> torch.Tensor:
        """:func:`marl_arms.control.task_space.jacobian_map` at ``q`` (N, 2, 7). Shape: (N, 2, 7, 7)."""
        return jacobian_map(self.fk.jacobian(q), self.base_rot, self.config)

    def task_deltas(self, q: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The ``delta`` actions of task-space ``actions`` at ``q``. Shapes: (N, 2, 7)."""
        return joint_step_of(self.task_matrix(q), actions, self.scale)
