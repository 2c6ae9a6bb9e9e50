"""Task-space actions (``action_mode="task"``): an end-effector twist and an elbow term per arm, mapped to joints.

Each agent's action ``a`` (7 values in [-1, 1]) is, in the arm's own base frame,

* ``a[0:3]``: the end effector's linear velocity, times ``max_ee_speed`` (m/s);
* ``a[3:6]``: its angular velocity, times ``max_ee_angular_speed`` (rad/s) — used with position targets too, where
  the hand's orientation is free: the action space is the same 7-D box in every mode, so every trainer, the joint
  agent, the safety filter and the ONNX export work unchanged;
* ``a[6]``: the elbow's self-motion: joint 3's unit step projected into the null space of the Jacobian, times the
  joint step ``max_joint_speed · dt``. For a 7-DOF arm with a 6-D twist that null space is one-dimensional: the
  elbow's turn about the shoulder-wrist line, which moves no end effector (to first order).

The twist is scaled to per-step action units, ``u = (v · dt / (max_ee_speed · dt), ω · dt / (max_ee_angular_speed
· dt))``, and mapped to joint steps by damped least squares on the analytic Jacobian of :mod:`marl_arms.control.ik`:
``Δq = J_uᵀ (J_u J_uᵀ + λ² I)⁻¹ u + a[6] · (I - J_u⁺ J_u) e_3 · max_joint_speed · dt`` with ``J_u`` the base-frame
Jacobian in those units (``λ = task_damping``, dimensionless). Then the joint speed limit: the whole ``Δq`` is scaled
down (its direction kept) where a joint would move faster than ``max_joint_speed``, and the result is applied as a
``delta`` action, with the same joint-limit clipping.

The 7 × 7 matrix ``M`` with ``Δq = M a`` is invertible away from the damping's effect, so a joint step of the
safety filter maps back to an action (:func:`task_actions`); where that action leaves the box [-1, 1], the filter
stands the arm still instead (:class:`marl_arms.safety.filter.SafetyFilter`).
"""

from __future__ import annotations

import torch

from marl_arms.config import EnvConfig
from marl_arms.control.ik import geometric_jacobian
from marl_arms.robot.kinematics import NUM_JOINTS, forward_kinematics

NULL_JOINT = 2
"""Joint 3 (index 2), the upper arm's rotation: its null-space projection is the elbow's self-motion."""


def task_space_matrix(frames: torch.Tensor, base_rotations: torch.Tensor, config: EnvConfig) -> torch.Tensor:
    """The linear map from a task-space action to the joint step it asks for (before the speed limit).

    Args:
        frames: World frames 0..7 of both arms at the current q. Shape: (..., 2, 8, 4, 4).
        base_rotations: Each arm's base rotation in the world. Shape: (2, 3, 3).
        config: The env config (``max_ee_speed``, ``max_ee_angular_speed``, ``max_joint_speed``, ``dt``,
            ``task_damping``).

    Returns:
        ``M`` with ``Δq = M a`` (rad per step). Shape: (..., 2, 7, 7).
    """
    return jacobian_map(geometric_jacobian(frames), base_rotations, config)


def jacobian_map(jac: torch.Tensor, base_rotations: torch.Tensor, config: EnvConfig) -> torch.Tensor:
    """:func:`task_space_matrix` from the world geometric Jacobians of both arms.

    Args:
        jac: ``(dp/dq; dω/dq)`` in the world. Shape: (..., 2, 6, 7).
        base_rotations: Each arm's base rotation in the world. Shape: (2, 3, 3).
        config: The env config.

    Returns:
        Shape: (..., 2, 7, 7).
    """
    to_base = base_rotations.transpose(-1, -2).to(jac)
    units = jac.new_tensor([config.max_ee_speed * config.dt] * 3 + [config.max_ee_angular_speed * config.dt] * 3)
    jac = torch.cat([to_base @ jac[..., :3, :], to_base @ jac[..., 3:, :]], -2) / units[:, None]
    eye = torch.eye(6, dtype=jac.dtype, device=jac.device)
    pinv = jac.transpose(-1, -2) @ torch.linalg.inv(jac @ jac.transpose(-1, -2) + config.task_damping**2 * eye)
    null = -(pinv @ jac[..., :, NULL_JOINT:NULL_JOINT + 1])
    null[..., NULL_JOINT, 0] += 1.0
    return torch.cat([pinv, null * (config.max_joint_speed * config.dt)], -1)


def joint_step_of(matrix: torch.Tensor, actions: torch.Tensor, joint_step: float) -> torch.Tensor:
    """Joint steps of task-space actions under the joint speed limit, as ``delta`` actions in [-1, 1].

    Args:
        matrix: :func:`task_space_matrix`. Shape: (..., 7, 7).
        actions: Task-space actions (clipped to [-1, 1] here). Shape: (..., 7).
        joint_step: ``max_joint_speed · dt`` (rad).

    Returns:
        The equivalent ``delta`` actions. Shape: (..., 7).
    """
    dq = (matrix @ actions.clamp(-1.0, 1.0)[..., None])[..., 0] / joint_step
    return dq / dq.abs().amax(-1, keepdim=True).clamp_min(1.0)


def task_actions(matrix: torch.Tensor, joint_actions: torch.Tensor, joint_step: float) -> torch.Tensor:
    """The task-space actions whose joint step is ``joint_actions`` (``delta`` units); may leave [-1, 1].

    Args:
        matrix: :func:`task_space_matrix`. Shape: (..., 7, 7).
        joint_actions: ``delta`` actions in [-1, 1]. Shape: (..., 7).
        joint_step: ``max_joint_speed · dt`` (rad).

    Returns:
        Task-space actions. Shape: (..., 7). Where ``matrix`` is singular (the elbow's null-space direction vanishes
        at some arm postures) no action asks for exactly that step: there the least-squares one (pseudo-inverse).
    """
    rhs = joint_actions[..., None] * joint_step
    solution, info = torch.linalg.solve_ex(matrix, rhs)
    singular = info != 0
    if singular.any():
        solution = solution.clone()
        solution[singular] = torch.linalg.pinv(matrix[singular]) @ rhs[singular]
    return solution[..., 0]


class TaskSpaceMap:
    """Task-space actions of both arms to ``delta`` actions, for joint angles given per call.

    Args:
        config: The env config (layout, speeds, damping).
        base_poses: Base pose of each arm in the world. Shape: (2, 4, 4).
        dtype: Floating dtype of the computation.
        device: Torch device.
    """

    def __init__(self, config: EnvConfig, base_poses: torch.Tensor, dtype: torch.dtype = torch.float64,
                 device: torch.device | str = "cpu") -> None:
        self.config = config
        self.base_poses = torch.as_tensor(base_poses, dtype=dtype, device=device)
        self.joint_step = config.max_joint_speed * config.dt

    def matrix(self, q: torch.Tensor) -> torch.Tensor:
        """:func:`task_space_matrix` at ``q`` (rad, shape (..., 2, 7)). Shape: (..., 2, 7, 7)."""
        if q.shape[-2:] != (2, NUM_JOINTS):
            raise ValueError(f"q must have shape (..., 2, {NUM_JOINTS}), got {tuple(q.shape)}")
        frames = forward_kinematics(q.to(self.base_poses.dtype), self.base_poses)
        return task_space_matrix(frames, self.base_poses[:, :3, :3], self.config)

    def joint_actions(self, q: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The ``delta`` actions that task-space ``actions`` ask for at ``q``. Shapes: (..., 2, 7)."""
        return joint_step_of(self.matrix(q), actions.to(self.base_poses.dtype), self.joint_step)

    def actions_for(self, q: torch.Tensor, joint_actions: torch.Tensor) -> torch.Tensor:
        """Task-space actions along the joint motion of ``delta`` ``joint_actions`` at ``q``, each arm's scaled down
        (direction kept) where it would leave [-1, 1]: how a joint-space controller drives a ``task`` env.
        Shapes: (..., 2, 7)."""
        task = task_actions(self.matrix(q), joint_actions.to(self.base_poses.dtype), self.joint_step)
        return task / task.abs().amax(-1, keepdim=True).clamp_min(1.0)
