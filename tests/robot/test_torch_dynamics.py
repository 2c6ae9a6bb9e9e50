"""The batched RNEA of :mod:`marl_arms.robot.torch_dynamics` equals Pinocchio's."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.robot.dynamics import DualArmDynamics, DynamicsConfig, friction_torque
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, NUM_JOINTS
from marl_arms.robot.torch_dynamics import TorchDualArmDynamics, TorchRNEA, base_gravity

BASE_POSES = EnvConfig().resolved_base_poses()


def random_states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(q, q̇, q̈)`` beyond the env's ranges (|q̇| <= 3 rad/s, |q̈| <= 30 rad/s²). Each (n, 2, 7)."""
    rng = np.random.default_rng(seed)
    return (rng.uniform(JOINT_LOWER - 0.5, JOINT_UPPER + 0.5, (n, 2, NUM_JOINTS)),
            rng.uniform(-3, 3, (n, 2, NUM_JOINTS)), rng.uniform(-30, 30, (n, 2, NUM_JOINTS)))


def tilted_poses(seed: int) -> np.ndarray:
    """Two random proper base poses (random rotations, gravity in every base direction). Shape: (2, 4, 4)."""
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (2, 1, 1))
    for pose in poses:
        rotation, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        pose[:3, :3] = rotation * np.sign(np.linalg.det(rotation))
        pose[:3, 3] = rng.uniform(-0.3, 0.3, 3)
    return poses


def lumpy_config() -> DynamicsConfig:
    """Non-default inertia: COMs off every axis, full inertia matrices (the zero-skipping must not matter)."""
    rng = np.random.default_rng(11)
    inertias = []
    for _ in range(NUM_JOINTS):
        rotation, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        inertias.append(rotation @ np.diag(rng.uniform(1e-3, 2e-3, 3)) @ rotation.T)
    return DynamicsConfig(masses=tuple(rng.uniform(0.2, 2.0, NUM_JOINTS)),
                          coms=tuple(map(tuple, rng.uniform(-0.05, 0.05, (NUM_JOINTS, 3)))),
                          inertias=tuple(tuple(map(tuple, m)) for m in inertias))


@pytest.mark.parametrize(("poses", "config"), [(BASE_POSES, None), (tilted_poses(1), None),
                                               (BASE_POSES, lumpy_config())], ids=["default", "tilted", "lumpy"])
def test_float64_equals_pinocchio(poses: np.ndarray, config: DynamicsConfig | None) -> None:
    q, qd, qdd = random_states(200, seed=0)
    reference = DualArmDynamics(poses, config)
    twin = TorchDualArmDynamics(poses, config, torch.float64)
    got = twin.rnea(*map(torch.as_tensor, (q, qd, qdd))).numpy()
    expected = reference.rnea(q, qd, qdd)
    assert np.abs(expected).max() > 10.0
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    friction_velocity = np.random.default_rng(1).uniform(-1, 1, q.shape)
    np.testing.assert_allclose(twin.joint_torques(*map(torch.as_tensor, (q, qd, qdd, friction_velocity))).numpy(),
                               reference.joint_torques(q, qd, qdd, friction_velocity), rtol=0, atol=1e-9)


def test_float32_is_close_to_float64() -> None:
    states = random_states(100, seed=2)
    exact = TorchDualArmDynamics(BASE_POSES).joint_torques(*map(torch.as_tensor, states))
    single = TorchDualArmDynamics(BASE_POSES, dtype=torch.float32).joint_torques(
        *(torch.as_tensor(x, dtype=torch.float32) for x in states))
    assert single.dtype == torch.float32
    torch.testing.assert_close(single.double(), exact, rtol=0, atol=1e-4 * float(exact.abs().max()))


def test_one_arm_batch_with_its_base_gravity() -> None:
    q, qd, qdd = (x[:, 1] for x in random_states(50, seed=3))  # (B, 7) states of arm 1
    rnea = TorchRNEA(DynamicsConfig())
    got = rnea(*map(torch.as_tensor, (q, qd, qdd)), torch.as_tensor(base_gravity(BASE_POSES[1], 9.81))).numpy()
    expected = DualArmDynamics(BASE_POSES).rnea(np.stack([q, q], 1), np.stack([qd, qd], 1), np.stack([qdd, qdd], 1))
    np.testing.assert_allclose(got, expected[:, 1], rtol=0, atol=1e-9)


def test_base_gravity_is_worlds_gravity_in_the_base_frame() -> None:
    np.testing.assert_allclose(base_gravity(np.eye(4), 9.81), [0.0, 0.0, -9.81])
    for pose in tilted_poses(4):
        np.testing.assert_allclose(pose[:3, :3] @ base_gravity(pose, 9.81), [0.0, 0.0, -9.81], atol=1e-12)


def test_friction_is_the_shared_function() -> None:
    qd = torch.linspace(-1, 1, 14, dtype=torch.float64).reshape(1, 2, 7)
    zeros = torch.zeros_like(qd)
    twin = TorchDualArmDynamics(BASE_POSES)
    friction = twin.joint_torques(zeros, qd, zeros) - twin.joint_torques(zeros, zeros, zeros) \
        - (twin.rnea(zeros, qd, zeros) - twin.rnea(zeros, zeros, zeros))
    np.testing.assert_allclose(friction.numpy(), friction_torque(qd.numpy(), DynamicsConfig()), atol=1e-12)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_equals_cpu() -> None:
    states = random_states(64, seed=5)
    cpu = TorchDualArmDynamics(BASE_POSES).joint_torques(*map(torch.as_tensor, states))
    cuda = TorchDualArmDynamics(BASE_POSES, device="cuda").joint_torques(
        *(torch.as_tensor(x, device="cuda") for x in states))
    torch.testing.assert_close(cuda.cpu(), cpu, rtol=0, atol=1e-9)
