"""Batched damped-least-squares (DLS) inverse kinematics of the 7-DOF arm: the classical reference.

Each iteration of :func:`solve_ik` takes, for every target and restart at once, the step

    dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e,        e = target - p(q)   (position only, 3 of 7 DOF used)

with the analytic position Jacobian ``J[:, i] = z_i × (p - o_i)`` (joint ``i + 1`` turns about ``z_i`` of frame
``i``, Denavit-Hartenberg), limits the step's largest joint change, and clamps ``q`` into Table 1's ranges after
every step (the limits are never exceeded). Several random starts per target run side by side; the one with the
smallest final error is kept.

:func:`solve_ik_pair` solves both arms of the torso. Its ``collision_aware`` variant adds a null-space motion
``(I - J⁺ J) ∇_q h(q)`` that raises a clearance hinge ``h`` (inter-arm clearance and self distances below
``D + margin``) using the redundant DOF without disturbing the end effectors to first order. The plain variant
solves each arm independently, as a per-arm IK would; :func:`collision_share` says how often such pairs collide.

All tensors are float64 by default; errors are reported in metres (``* 1e3`` for mm).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, NUM_JOINTS, forward_kinematics
from marl_arms.robot.segment_distance import capsule_distances


@dataclass
class IKResult:
    """Outcome of a batched solve.

    Attributes:
        q: Best joint angles found (rad), inside the limits. Shape: (N, 7) or (N, 2, 7).
        error: End-effector position error of ``q`` (m). Shape: (N,) or (N, 2).
        seconds: Wall time of the whole batched solve (s).
    """

    q: torch.Tensor
    error: torch.Tensor
    seconds: float

    @property
    def seconds_per_solve(self) -> float:
        """Wall time divided by the number of targets (arms counted separately)."""
        return self.seconds / max(1, self.error.numel())


def limits(like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Table 1's joint limits as tensors of ``like``'s dtype and device. Shapes: (7,), (7,)."""
    lo = torch.as_tensor(JOINT_LOWER, dtype=like.dtype, device=like.device)
    return lo, torch.as_tensor(JOINT_UPPER, dtype=like.dtype, device=like.device)


_LIMIT_LISTS = (JOINT_LOWER.tolist(), JOINT_UPPER.tolist())
"""Table 1's limits as Python lists: ``torch.compile`` traces them as constants (a numpy array would not)."""


def joint_limit_gradient(q: torch.Tensor) -> torch.Tensor:
    """``∂H/∂q`` of Chan & Dubey's joint-limit measure ``H(q) = Σ_i r_i² / (4 (u_i - q_i)(q_i - l_i))`` (r = u - l;
    Table 1's limits l, u): zero at mid-range, growing without bound towards a limit, its sign that of the nearer
    limit. Shape: (..., 7)."""
    lo, hi = q.new_tensor(_LIMIT_LISTS[0]), q.new_tensor(_LIMIT_LISTS[1])
    return (hi - lo) ** 2 * (2 * q - hi - lo) / (4 * ((hi - q) * (q - lo)).clamp_min(1e-8) ** 2)


def position_jacobian(frames: torch.Tensor) -> torch.Tensor:
    """Analytic position Jacobian of the end effector.

    Args:
        frames: Frame transforms 0..7 (world or base). Shape: (..., 8, 4, 4).

    Returns:
        ``dp/dq`` in the frames' coordinates. Shape: (..., 3, 7).
    """
    axes = frames[..., :NUM_JOINTS, :3, 2]  # z_i of frames 0..6: (..., 7, 3)
    lever = frames[..., NUM_JOINTS:, :3, 3] - frames[..., :NUM_JOINTS, :3, 3]  # p - o_i
    return torch.linalg.cross(axes, lever, dim=-1).transpose(-1, -2)


def geometric_jacobian(frames: torch.Tensor) -> torch.Tensor:
    """Analytic geometric Jacobian of the end effector: the position rows of :func:`position_jacobian` over the
    angular rows ``z_i``.

    Args:
        frames: Frame transforms 0..7 (world or base). Shape: (..., 8, 4, 4).

    Returns:
        ``(dp/dq; dω/dq)`` in the frames' coordinates. Shape: (..., 6, 7).
    """
    return torch.cat([position_jacobian(frames), frames[..., :NUM_JOINTS, :3, 2].transpose(-1, -2)], -2)


def dls_step(jac: torch.Tensor, err: torch.Tensor, damping: float) -> torch.Tensor:
    """Damped least-squares step ``Jᵀ (J Jᵀ + λ² I)⁻¹ e``.

    Args:
        jac: Jacobians. Shape: (..., K, 7) (K = 3: position, 6: position and orientation).
        err: Task-space errors, ``target - p`` for position. Shape: (..., K).
        damping: λ (in the units of ``err``).

    Returns:
        Joint steps. Shape: (..., 7).
    """
    eye = torch.eye(jac.shape[-2], dtype=jac.dtype, device=jac.device)
    gram = jac @ jac.transpose(-1, -2) + damping**2 * eye
    return (jac.transpose(-1, -2) @ torch.linalg.solve(gram, err[..., None]))[..., 0]


def null_space_step(jac: torch.Tensor, grad: torch.Tensor, damping: float) -> torch.Tensor:
    """Projects ``grad`` into the (damped) null space of ``jac``: ``(I - J⁺ J) g`` with ``J⁺ = Jᵀ(JJᵀ+λ²I)⁻¹``.

    Args:
        jac: Jacobians. Shape: (..., 3, 7).
        grad: Joint-space directions. Shape: (..., 7).
        damping: λ (m).

    Returns:
        The projected directions. Shape: (..., 7).
    """
    return grad - dls_step(jac, (jac @ grad[..., None])[..., 0], damping)


def _limit_step(dq: torch.Tensor, max_step: float) -> torch.Tensor:
    """Scales each step so that its largest joint change is at most ``max_step`` rad. Shape: (..., 7)."""
    biggest = dq.abs().amax(-1, keepdim=True).clamp_min(1e-12)
    return dq * (max_step / biggest).clamp(max=1.0)


def random_configs(shape: tuple[int, ...], generator: torch.Generator, like: torch.Tensor) -> torch.Tensor:
    """Uniform joint angles within the limits. Shape: (*shape, 7)."""
    lo, hi = limits(like)
    u = torch.rand(*shape, NUM_JOINTS, generator=generator, dtype=like.dtype).to(like.device)
    return lo + (hi - lo) * u


def _flatten_targets(targets: torch.Tensor, base_poses: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Targets and per-row base poses, flattened to (M, 3) and (M, 4, 4)."""
    if targets.shape[-1] != 3 or targets.dim() not in (2, 3):
        raise ValueError(f"targets must have shape (N, 3) or (N, 2, 3), got {tuple(targets.shape)}")
    poses = base_poses.expand(*targets.shape[:-1], 4, 4) if base_poses.dim() == 2 else base_poses
    if targets.dim() == 3:
        poses = poses.expand(targets.shape[0], *poses.shape[-3:])
    return targets.reshape(-1, 3), poses.reshape(-1, 4, 4)


def solve_ik(
    targets: torch.Tensor | np.ndarray,
    base_poses: torch.Tensor | np.ndarray | None = None,
    iterations: int = 100,
    restarts: int = 8,
    damping: float = 0.01,
    max_step: float = 0.3,
    tolerance: float = 1e-7,
    q_init: torch.Tensor | None = None,
    seed: int = 0,
    dtype: torch.dtype = torch.float64,
) -> IKResult:
    """Batched DLS position IK with joint limits and random restarts (each arm solved on its own).

    Args:
        targets: End-effector targets in the world (m). Shape: (N, 3) or (N, 2, 3) (both arms of the torso).
        base_poses: World base pose of the arm(s): (4, 4) for all rows, (2, 4, 4) with (N, 2, 3) targets, or one
            per row. ``None`` is the identity (targets in the arm's base frame).
        iterations: DLS iterations per restart.
        restarts: Starts per target; the first is ``q_init`` when given, the others uniform random.
        damping: λ of the damped pseudo-inverse (m).
        max_step: Largest joint change per iteration (rad).
        tolerance: Error (m) below which a row stops moving.
        q_init: Optional first start. Shape: like the result's ``q``.
        seed: Seed of the random starts.
        dtype: Computation dtype.

    Returns:
        The best solution per target with its error and the wall time.
    """
    start = time.perf_counter()
    targets = torch.as_tensor(targets, dtype=dtype)
    poses = torch.eye(4, dtype=dtype) if base_poses is None else torch.as_tensor(base_poses, dtype=dtype)
    flat_t, flat_p = _flatten_targets(targets, poses.to(targets.device))
    gen = torch.Generator().manual_seed(seed)
    q = random_configs((restarts, flat_t.shape[0]), gen, flat_t)
    if q_init is not None:
        q[0] = torch.as_tensor(q_init, dtype=dtype, device=q.device).reshape(-1, NUM_JOINTS)
    q, err = _iterate(q, flat_t, flat_p, iterations, damping, max_step, tolerance)
    best = err.argmin(0)
    rows = torch.arange(flat_t.shape[0], device=q.device)
    q_best, err_best = q[best, rows], err[best, rows]
    shape = targets.shape[:-1]
    return IKResult(q_best.reshape(*shape, NUM_JOINTS), err_best.reshape(shape), time.perf_counter() - start)


def _iterate(q: torch.Tensor, target: torch.Tensor, poses: torch.Tensor, iterations: int, damping: float,
             max_step: float, tolerance: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Runs the clamped DLS iterations. Shapes: q (R, M, 7), target (M, 3), poses (M, 4, 4) -> (R, M, 7), (R, M)."""
    lo, hi = limits(q)
    for _ in range(iterations):
        frames = forward_kinematics(q, poses)
        e = target - frames[..., NUM_JOINTS, :3, 3]
        active = (e.norm(dim=-1, keepdim=True) > tolerance).to(q.dtype)
        dq = _limit_step(dls_step(position_jacobian(frames), e, damping), max_step)
        q = torch.clamp(q + active * dq, lo, hi)
    err = (target - forward_kinematics(q, poses)[..., NUM_JOINTS, :3, 3]).norm(dim=-1)
    return q, err


# ---------------------------------------------------------------------------------------------------- two arms
def pair_distances(q: torch.Tensor, base_poses: torch.Tensor, link_radii: tuple[float, float, float]
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """Clearance and self distances of both arms with the torch capsule kernel (differentiable).

    Args:
        q: Joint angles of both arms. Shape: (..., 2, 7).
        base_poses: World base poses. Shape: (2, 4, 4).
        link_radii: Capsule radii (m).

    Returns:
        ``(clearance (...,), self_distance (..., 2))`` in metres.
    """
    return capsule_distances(forward_kinematics(q, base_poses), link_radii)


def clearance_hinge(q: torch.Tensor, base_poses: torch.Tensor, link_radii: tuple[float, float, float],
                    threshold: float, margin: float) -> torch.Tensor:
    """``relu(D + margin - clearance) + Σ_arms relu(D + margin - self distance)`` (m). Shape: (...,)."""
    clearance, self_d = pair_distances(q, base_poses, link_radii)
    bound = threshold + margin
    return torch.relu(bound - clearance) + torch.relu(bound - self_d).sum(-1)


def collision_share(q: torch.Tensor, base_poses: torch.Tensor, link_radii: tuple[float, float, float],
                    threshold: float) -> float:
    """Share of configurations (shape (N, 2, 7)) whose clearance or a self distance is below ``threshold``."""
    with torch.no_grad():
        clearance, self_d = pair_distances(q, base_poses.to(q.dtype), link_radii)
    return float(((clearance < threshold) | (self_d < threshold).any(-1)).to(torch.float64).mean())


def solve_ik_pair(
    targets: torch.Tensor | np.ndarray,
    base_poses: torch.Tensor | np.ndarray,
    link_radii: tuple[float, float, float] = (0.04, 0.035, 0.03),
    threshold: float = 0.02,
    collision_aware: bool = False,
    margin: float = 0.03,
    null_gain: float = 2.0,
    null_iterations: int = 60,
    **kwargs,
) -> IKResult:
    """Both arms' IK for the same targets; optionally followed by null-space clearance repair.

    The plain variant is :func:`solve_ik` on the (N, 2, 3) targets: each arm solved independently (the clearance
    is never looked at). The collision-aware variant then runs ``null_iterations`` steps of
    ``dq = DLS(e) + (I - J⁺J)(-null_gain ∇_q h)`` per arm, ``h`` = :func:`clearance_hinge`, clamped to the limits.

    Args:
        targets: World targets of both arms (m). Shape: (N, 2, 3).
        base_poses: World base poses. Shape: (2, 4, 4).
        link_radii: Capsule radii (m).
        threshold: The paper's D (m).
        collision_aware: Run the null-space repair.
        margin: Extra clearance sought above D (m).
        null_gain: Gain on the hinge gradient (rad per m of hinge).
        null_iterations: Repair iterations.
        **kwargs: Passed to :func:`solve_ik` (``iterations``, ``restarts``, ``damping``, ``seed``, ...).

    Returns:
        Joint angles (N, 2, 7), errors (N, 2) and the total wall time.
    """
    result = solve_ik(targets, base_poses, **kwargs)
    if not collision_aware:
        return result
    start = time.perf_counter()
    dtype = result.q.dtype
    poses, tgt = torch.as_tensor(base_poses, dtype=dtype), torch.as_tensor(targets, dtype=dtype)
    q, err = _repair(result.q, tgt, poses, link_radii, threshold, margin, null_gain, null_iterations,
                     kwargs.get("damping", 0.01), kwargs.get("max_step", 0.3))
    return IKResult(q, err, result.seconds + time.perf_counter() - start)


def _repair(q: torch.Tensor, target: torch.Tensor, poses: torch.Tensor, link_radii: tuple[float, float, float],
            threshold: float, margin: float, gain: float, iterations: int, damping: float, max_step: float
            ) -> tuple[torch.Tensor, torch.Tensor]:
    """Null-space clearance repair. Shapes: q (N, 2, 7), target (N, 2, 3) -> q (N, 2, 7), error (N, 2)."""
    lo, hi = limits(q)
    for _ in range(iterations):
        q = q.detach().requires_grad_(True)
        hinge = clearance_hinge(q, poses, link_radii, threshold, margin)
        (grad,) = torch.autograd.grad(hinge.sum(), q)
        with torch.no_grad():
            frames = forward_kinematics(q, poses)
            jac = position_jacobian(frames)
            e = target - frames[..., NUM_JOINTS, :3, 3]
            dq = dls_step(jac, e, damping) + null_space_step(jac, -gain * grad, damping)
            q = torch.clamp(q + _limit_step(dq, max_step), lo, hi)
    q = q.detach()
    # a few plain DLS steps to restore the end-effector accuracy the repair may have cost (clamped)
    q, err = _iterate(q[None].reshape(1, -1, NUM_JOINTS), target.reshape(-1, 3),
                      poses.expand(target.shape[0], 2, 4, 4).reshape(-1, 4, 4), 20, damping, max_step, 1e-7)
    return q.reshape(target.shape[0], 2, NUM_JOINTS), err.reshape(target.shape[0], 2)
