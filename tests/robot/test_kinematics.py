"""Forward kinematics: Table 1 geometry, numpy = torch, link lengths, limits, the fast numba path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.robot.fast_fk import DualArmFK
from marl_arms.robot.kinematics import (
    JOINT_LOWER,
    JOINT_UPPER,
    clip_to_limits,
    end_effector_pose,
    euler_zyx,
    forward_kinematics,
)


def random_q(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(JOINT_LOWER, JOINT_UPPER, (n, 7))


def test_zero_pose_matches_table_1():
    frames = forward_kinematics(np.zeros(7))
    origins = frames[:, :3, 3]
    np.testing.assert_allclose(origins[3], [-0.30, 0.0, 0.0], atol=1e-12)  # upper arm along -x0
    np.testing.assert_allclose(origins[5], [-0.30, 0.25, 0.0], atol=1e-12)  # forearm along +y0
    np.testing.assert_allclose(origins[7], [-0.30, 0.35, 0.0], atol=1e-12)  # hand, a7 = -10 cm


def test_numpy_and_torch_agree_and_types_follow_input():
    q = random_q(256)
    f_np = forward_kinematics(q)
    f_t = forward_kinematics(torch.tensor(q))
    assert isinstance(f_np, np.ndarray) and isinstance(f_t, torch.Tensor)
    assert f_np.shape == (256, 8, 4, 4)
    np.testing.assert_allclose(f_np, f_t.numpy(), atol=1e-9)


def test_torch_is_differentiable():
    q = torch.tensor(random_q(4), requires_grad=True)
    forward_kinematics(q)[..., 7, :3, 3].sum().backward()
    assert q.grad is not None and torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0


def test_link_lengths_preserved_and_rotations_proper():
    frames = forward_kinematics(random_q(500, seed=1))
    o = frames[..., :3, 3]
    for a, b, length in ((2, 3, 0.30), (4, 5, 0.25), (6, 7, 0.10)):
        np.testing.assert_allclose(np.linalg.norm(o[:, b] - o[:, a], axis=-1), length, atol=1e-12)
    for a, b in ((0, 2), (3, 4), (5, 6)):
        np.testing.assert_allclose(o[:, a], o[:, b], atol=1e-12)  # coincident frame origins
    rot = frames[..., :3, :3]
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-9)


def test_base_pose_applies_on_the_left():
    q = random_q(3, seed=2)
    base = EnvConfig().resolved_base_poses()[1]
    np.testing.assert_allclose(forward_kinematics(q, base), base @ forward_kinematics(q), atol=1e-12)


def test_euler_zyx_round_trip():
    rot = forward_kinematics(random_q(100, seed=3))[:, 7, :3, :3]
    yaw, pitch, roll = np.moveaxis(euler_zyx(rot), -1, 0)
    cz, sz, cy, sy, cx, sx = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    rebuilt = np.stack([
        np.stack([cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx], -1),
        np.stack([sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx], -1),
        np.stack([-sy, cy * sx, cy * cx], -1),
    ], -2)
    np.testing.assert_allclose(rebuilt, rot, atol=1e-9)
    p, phi = end_effector_pose(random_q(2))
    assert p.shape == (2, 3) and phi.shape == (2, 3)


def test_clip_to_limits_counts_clipped_joints():
    q = np.zeros((2, 7))
    q[0, 0], q[1, 3] = 5.0, -5.0
    clipped, count = clip_to_limits(q)
    assert count.tolist() == [1, 1]
    assert np.all(clipped >= JOINT_LOWER) and np.all(clipped <= JOINT_UPPER)


def test_bad_shape_is_rejected():
    with pytest.raises(ValueError, match=r"\(\.\.\., 7\)"):
        forward_kinematics(np.zeros(6))


@pytest.mark.parametrize("seed", range(3))
def test_fast_fk_equals_reference(seed):
    base = EnvConfig().resolved_base_poses()
    fk = DualArmFK(base)
    q = random_q(2, seed)
    frames = fk.update(q)
    expected = np.stack([forward_kinematics(q[i], base[i]) for i in range(2)])
    np.testing.assert_allclose(frames, expected, atol=1e-12)
    from marl_arms.robot.collision import capsule_poses

    rot, ctr = capsule_poses(expected)
    np.testing.assert_allclose(fk.rotations, rot, atol=1e-12)
    np.testing.assert_allclose(fk.centres, ctr, atol=1e-12)
