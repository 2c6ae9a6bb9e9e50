"""Data and per-sample geometry of the paper's differentiable-FK training (section II, step 2; section III).

Step 2 of the paper: each pair ``((C1, C2), (A1, A2))`` is drawn as joint angles uniform within Table 1's ranges
(both arms independently) and the end-effector coordinates ``C_k`` by forward kinematics. Here ``C_k`` is in the
**world** frame, each arm placed by :meth:`marl_arms.config.EnvConfig.resolved_base_poses`, so the network sees the
same targets the environment gives. Like the paper, the angles are **not** filtered for collisions by default
(``filter_collisions=False``): a share of the default layout's random pairs collide (docs/results/index.md, the
paper's method), so some targets are only reachable by colliding configurations or by a different, free solution.
``filter_collisions=True`` keeps only collision-free source angles (the environment's own target distribution).

:class:`FKTargetGeometry` evaluates a batch of predicted angles against the targets: end-effector distances,
clearance and self distances (the torch capsule kernel :mod:`marl_arms.robot.segment_distance`, checked against coal in
its own tests), joint-limit violations and the paper's accuracy metric (Fig. 7): the mean over arms and samples of
``<r̂_achieved, r̂_target>`` where ``r`` is the end effector's radius vector **from its own arm's base origin**
(the shoulder) — the paper does not say which origin; the shoulder is the one where the metric is meaningful
per arm (a world origin between the shoulders would make every target near-parallel to the torso's axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from marl_arms.config import EnvConfig
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, NUM_JOINTS, forward_kinematics
from marl_arms.robot.segment_distance import capsule_distances


@dataclass
class FKDataset:
    """Pairs of targets and the joint angles that generated them.

    Attributes:
        targets: End-effector coordinates (C1, C2) in the world (m). Shape: (n, 2, 3).
        q: Source joint angles (A1, A2) (rad). Shape: (n, 2, 7).
    """

    targets: torch.Tensor
    q: torch.Tensor

    def __len__(self) -> int:
        return self.targets.shape[0]


@dataclass
class BatchGeometry:
    """Per-sample quantities of predicted angles (float tensors unless noted).

    Attributes:
        distance: End-effector distance to the target per arm (m). Shape: (n, 2).
        clearance: Signed inter-arm link-surface clearance (m). Shape: (n,).
        self_distance: Signed upper-arm/hand distance per arm (m). Shape: (n, 2).
        collides: Clearance or a self distance below D (bool). Shape: (n,).
        out_of_limits: Some joint of either arm outside Table 1's range (bool). Shape: (n,).
        accuracy: Cosine between achieved and target radius vectors per arm. Shape: (n, 2).
    """

    distance: torch.Tensor
    clearance: torch.Tensor
    self_distance: torch.Tensor
    collides: torch.Tensor
    out_of_limits: torch.Tensor
    accuracy: torch.Tensor

    @property
    def invalid(self) -> torch.Tensor:
        """Samples fined by the paper: collision or limit violation (bool). Shape: (n,)."""
        return self.collides | self.out_of_limits


class FKTargetGeometry:
    """Base poses, joint limits and collision model of the two arms, as tensors.

    Args:
        env: The environment config (base poses, link radii, threshold D).
        device: Torch device.
        dtype: Torch dtype.
    """

    def __init__(self, env: EnvConfig, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32):
        self.base_poses = torch.as_tensor(env.resolved_base_poses(), dtype=dtype, device=device)
        self.origins = self.base_poses[:, :3, 3]
        self.lower = torch.as_tensor(JOINT_LOWER, dtype=dtype, device=device)
        self.upper = torch.as_tensor(JOINT_UPPER, dtype=dtype, device=device)
        self.link_radii = env.link_radii
        self.threshold = env.collision_threshold

    def frames(self, q: torch.Tensor) -> torch.Tensor:
        """World frames of both arms. Shapes: q (n, 2, 7) -> (n, 2, 8, 4, 4)."""
        return forward_kinematics(q, self.base_poses)

    def evaluate(self, q: torch.Tensor, targets: torch.Tensor) -> BatchGeometry:
        """All per-sample quantities; ``distance`` and the distances keep the autograd graph.

        Args:
            q: Predicted joint angles (rad). Shape: (n, 2, 7).
            targets: Targets (m). Shape: (n, 2, 3).
        """
        frames = self.frames(q)
        ee = frames[..., NUM_JOINTS, :3, 3]
        clearance, self_d = capsule_distances(frames, self.link_radii)
        d = self.threshold
        collides = (clearance.detach() < d) | (self_d.detach() < d).any(-1)
        out = ((q.detach() < self.lower) | (q.detach() > self.upper)).flatten(-2).any(-1)
        return BatchGeometry((ee - targets).norm(dim=-1), clearance, self_d, collides, out,
                             radius_cosine(ee.detach(), targets, self.origins))

    def uniform_q(self, n: int, generator: torch.Generator) -> torch.Tensor:
        """Joint angles uniform within the limits (step 2.1). Shape: (n, 2, 7)."""
        u = torch.rand(n, 2, NUM_JOINTS, generator=generator, dtype=self.lower.dtype).to(self.lower.device)
        return self.lower + (self.upper - self.lower) * u


def radius_cosine(achieved: torch.Tensor, target: torch.Tensor, origins: torch.Tensor) -> torch.Tensor:
    """The paper's accuracy: ``<(p - o)/|p - o|, (t - o)/|t - o|>`` per arm.

    Args:
        achieved: End-effector positions. Shape: (n, 2, 3).
        target: Targets. Shape: (n, 2, 3).
        origins: Base origin of each arm. Shape: (2, 3).

    Returns:
        Cosines in [-1, 1]. Shape: (n, 2).
    """
    a = torch.nn.functional.normalize(achieved - origins, dim=-1)
    b = torch.nn.functional.normalize(target - origins, dim=-1)
    return (a * b).sum(-1)


def make_dataset(n: int, geometry: FKTargetGeometry, seed: int, filter_collisions: bool = False,
                 chunk: int = 50_000) -> FKDataset:
    """Step 2: ``n`` pairs of uniform joint angles and their world end-effector coordinates.

    Args:
        n: Number of pairs.
        geometry: Arms and limits.
        seed: Seed of the angle generator.
        filter_collisions: Keep only collision-free source angles (the paper keeps all).
        chunk: Samples generated per FK call.

    Returns:
        The dataset on the geometry's device.
    """
    gen = torch.Generator().manual_seed(seed)
    targets, qs, have = [], [], 0
    while have < n:
        q = geometry.uniform_q(chunk, gen)
        with torch.no_grad():
            frames = geometry.frames(q)
            if filter_collisions:
                clearance, self_d = capsule_distances(frames, geometry.link_radii)
                free = (clearance >= geometry.threshold) & (self_d >= geometry.threshold).all(-1)
                q, frames = q[free], frames[free]
        targets.append(frames[..., NUM_JOINTS, :3, 3])
        qs.append(q)
        have += q.shape[0]
    return FKDataset(torch.cat(targets)[:n].contiguous(), torch.cat(qs)[:n].contiguous())
