"""The geometry of :mod:`marl_arms.robot.geometry`: both backends agree, and every user measures with it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.robot.collision import CoalCollisionChecker
from marl_arms.robot.geometry import DualArmGeometry
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, forward_kinematics
from marl_arms.safety.filter import SafetyFilter


def _random_q(n: int, seed: int) -> torch.Tensor:
    """Uniform joint angles within Table 1's limits. Shape: (n, 2, 7)."""
    return torch.as_tensor(JOINT_LOWER + np.random.default_rng(seed).random((n, 2, 7)) * (JOINT_UPPER - JOINT_LOWER))


def test_torch_and_coal_backends_agree_on_10000_configurations() -> None:
    ours_geometry = DualArmGeometry.from_config(EnvConfig(), torch.float64, backend="torch")
    coal_geometry = DualArmGeometry.from_config(EnvConfig(), torch.float64, backend="coal")
    q = _random_q(10_000, 2).numpy().copy()
    q[:500, 1] = q[:500, 0]  # both arms in the same joint pose (mirrored links, many near-parallel pairs)
    q[500:1000, :, 3:] = 0.0  # straight wrists and elbows: collinear links within an arm
    q_t = torch.as_tensor(q)
    for ours, theirs in zip(ours_geometry(q_t), coal_geometry(q_t)):
        torch.testing.assert_close(ours, theirs, atol=1e-6, rtol=0)
    clearance = ours_geometry(q_t)[1]
    assert (clearance < 0).any() and (clearance > 0.05).any()
    checker = CoalCollisionChecker(EnvConfig().link_radii)  # and both against the reference checker itself
    frames = forward_kinematics(q[:200], EnvConfig().resolved_base_poses())
    np.testing.assert_allclose(clearance[:200].numpy(), [checker.distances(f).clearance for f in frames], atol=1e-6)


@pytest.mark.parametrize("backend", ["torch", "coal"])
def test_joint_first_is_the_batch_first_geometry_with_the_separation(backend: str) -> None:
    geometry = DualArmGeometry.from_config(EnvConfig(), torch.float64, backend=backend)
    q = _random_q(50, 3)
    ee, clearance, self_d, separation = geometry.joint_first(q.permute(2, 1, 0))
    for a, b in zip(geometry(q), (ee.permute(2, 1, 0), clearance, self_d.T)):
        assert torch.equal(a, b)
    norm = separation.norm(dim=0)
    assert separation.shape == (3, 50) and torch.allclose(norm[norm > 0], torch.ones_like(norm[norm > 0]))


def test_the_env_and_the_safety_filter_measure_with_the_same_geometry() -> None:
    config = EnvConfig()
    q = _random_q(100, 4)
    env = BatchedDualArmEnv(config, 2, dtype=torch.float64)
    expected = DualArmGeometry.from_config(config, torch.float64)(q)
    for ours in (env.geometry(q), SafetyFilter(config)._geometry(q)):
        for a, b in zip(ours, expected):
            assert torch.equal(a, b)
    assert env.fk is env.arm_geometry.fk


def test_an_unknown_backend_is_refused() -> None:
    with pytest.raises(ValueError, match=r"collision_backend must be one of \['torch', 'coal'\], got 'fcl'"):
        DualArmGeometry.from_config(EnvConfig(), backend="fcl")
