"""Task-space actions (:mod:`marl_arms.control.task_space`): the Jacobian, the twist-to-joint map and the env's use of
it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.ik import geometric_jacobian, random_configs
from marl_arms.control.task_space import NULL_JOINT, TaskSpaceMap, task_actions
from marl_arms.envs.parallel_env import DualArmParallelEnv
from marl_arms.robot.kinematics import NUM_JOINTS, forward_kinematics

CONFIG = EnvConfig(action_mode="task")
BASES = torch.as_tensor(CONFIG.resolved_base_poses())


def _rotation_log(r: torch.Tensor) -> torch.Tensor:
    """Rotation vector of a small rotation matrix (first order is enough for finite differences). Shape: (3,)."""
    skew = 0.5 * (r - r.T)
    return torch.stack([skew[2, 1], skew[0, 2], skew[1, 0]])


def test_geometric_jacobian_matches_finite_differences() -> None:
    q = random_configs((4,), torch.Generator().manual_seed(0), BASES)
    jac = geometric_jacobian(forward_kinematics(q, BASES[0]))
    h = 1e-6
    for k in range(4):
        tip = forward_kinematics(q[k], BASES[0])[-1]
        for j in range(NUM_JOINTS):
            dq = torch.zeros(NUM_JOINTS, dtype=q.dtype)
            dq[j] = h
            moved = forward_kinematics(q[k] + dq, BASES[0])[-1]
            torch.testing.assert_close(jac[k, :3, j], (moved[:3, 3] - tip[:3, 3]) / h, atol=1e-5, rtol=0)
            torch.testing.assert_close(jac[k, 3:, j], _rotation_log(moved[:3, :3] @ tip[:3, :3].T) / h, atol=1e-5,
                                       rtol=0)


def _q(seed: int, n: int = 8) -> torch.Tensor:
    """Joint angles of both arms away from the limits. Shape: (n, 2, 7)."""
    return 0.6 * random_configs((n, 2), torch.Generator().manual_seed(seed), BASES)


def test_zero_action_leaves_the_joints_unchanged() -> None:
    q = _q(1)
    assert torch.equal(TaskSpaceMap(CONFIG, BASES).joint_actions(q, torch.zeros_like(q)), torch.zeros_like(q))


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_linear_twist_moves_the_end_effector_along_it(axis: int) -> None:
    """A small linear twist (in the base frame) moves the hand by twist · max_ee_speed · dt to first order, without
    turning it."""
    space, q = TaskSpaceMap(CONFIG, BASES), _q(2)
    action = torch.zeros_like(q)
    action[..., axis] = 0.02
    step = space.joint_actions(q, action) * space.joint_step
    before, after = forward_kinematics(q, BASES)[..., -1, :, :], forward_kinematics(q + step, BASES)[..., -1, :, :]
    moved = (BASES[:, :3, :3].transpose(-1, -2) @ (after[..., :3, 3] - before[..., :3, 3])[..., None])[..., 0]
    expected = torch.zeros(3, dtype=q.dtype)
    expected[axis] = 0.02 * CONFIG.max_ee_speed * CONFIG.dt
    torch.testing.assert_close(moved, expected.expand_as(moved), atol=2e-5, rtol=0)  # 0.5 mm step, 20 µm tolerance
    turned = (after[..., :3, :3] @ before[..., :3, :3].transpose(-1, -2) - torch.eye(3, dtype=q.dtype)).abs()
    assert float(turned.max()) < 1e-3


def test_elbow_term_moves_joint_3_but_not_the_hand() -> None:
    space, q = TaskSpaceMap(CONFIG, BASES), _q(3)
    action = torch.zeros_like(q)
    action[..., 6] = 0.2
    step = space.joint_actions(q, action) * space.joint_step
    assert float(step[..., NULL_JOINT].abs().min()) > 0.0
    before, after = forward_kinematics(q, BASES)[..., -1, :3, 3], forward_kinematics(q + step, BASES)[..., -1, :3, 3]
    assert float((after - before).norm(dim=-1).max()) < 0.2 * float(step.norm(dim=-1).max()) * 0.05


def test_joint_speed_limit_keeps_the_direction() -> None:
    space, q = TaskSpaceMap(CONFIG, BASES), _q(4)
    action = torch.ones_like(q)
    fast = space.joint_actions(q, action)
    assert float(fast.abs().amax(-1).max()) <= 1.0 + 1e-12
    slow = space.joint_actions(q, 0.01 * action)
    cosine = (fast * slow).sum(-1) / (fast.norm(dim=-1) * slow.norm(dim=-1))
    assert float(cosine.min()) > 1.0 - 1e-9


def test_task_actions_invert_the_map() -> None:
    space, q = TaskSpaceMap(CONFIG, BASES), _q(5)
    action = 0.3 * torch.rand(q.shape, generator=torch.Generator().manual_seed(5), dtype=q.dtype) - 0.15
    joint = space.joint_actions(q, action)
    torch.testing.assert_close(task_actions(space.matrix(q), joint, space.joint_step), action, atol=1e-9, rtol=0)


def test_task_actions_of_a_singular_map_are_the_least_squares_ones() -> None:
    """A singular map (as at postures where the elbow's null-space direction vanishes) gets the pseudo-inverse's
    answer instead of an error; the invertible rows of the same batch keep the exact inverse."""
    rng = np.random.default_rng(0)
    good = torch.as_tensor(rng.normal(size=(7, 7)))
    singular = good.clone()
    singular[:, 6] = 0.0  # the elbow column vanishes
    joint = torch.as_tensor(rng.uniform(-1, 1, size=(2, 7)))
    task = task_actions(torch.stack([good, singular]), joint, 0.05)
    assert torch.isfinite(task).all()
    torch.testing.assert_close(good @ task[0], joint[0] * 0.05)
    torch.testing.assert_close(task[1], torch.linalg.pinv(singular) @ (joint[1] * 0.05))


def test_task_env_reaches_a_target_with_a_proportional_twist() -> None:
    """The ParallelEnv under task-space actions: a twist proportional to the observed error (base frame) brings
    each hand within 1 mm of its target; the same controller in delta mode does not (the test has teeth)."""
    for mode, reaches in (("task", True), ("delta", False)):
        env = DualArmParallelEnv(EnvConfig(action_mode=mode, max_steps=60))
        obs, _ = env.reset(seed=3)
        step = env.config.max_ee_speed * env.config.dt
        for _ in range(60):
            error = {a: env.sim.target_pos[env.sim.t][i] - env.sim.ee_pos[i] for i, a in enumerate(env.agents)}
            actions = {a: np.concatenate([np.clip(env.sim.base_poses[i, :3, :3].T @ error[a] / step, -1, 1),
                                          np.zeros(4)]) for i, a in enumerate(env.agents)}
            obs, _, _, _, infos = env.step(actions)
        assert (max(infos[a]["pos_error"] for a in env.possible_agents) < 1e-3) == reaches


@pytest.mark.parametrize("key", ["max_ee_speed", "max_ee_angular_speed", "task_damping"])
def test_bad_task_space_settings_are_errors(key: str) -> None:
    with pytest.raises(ValueError, match=key):
        EnvConfig.from_dict({"action_mode": "task", key: 0.0})

