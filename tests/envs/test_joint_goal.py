"""The joint-space goal of ``observe_joint_goal``: an IK solution of the targets alone, independent of the batch."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms import parallel_env
from marl_arms.config import EnvConfig
from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.envs.joint_goal import EpisodePool, joint_goals
from marl_arms.envs.layout_spec import joint_goal_slots, observation_dim, state_dim
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, forward_kinematics


def _env(n: int = 256, seed: int = 0, **overrides) -> BatchedDualArmEnv:
    return BatchedDualArmEnv(EnvConfig(observe_joint_goal=True, **overrides), n, dtype=torch.float64, seed=seed)


def test_goals_reach_the_targets_inside_the_limits_collision_free() -> None:
    env = _env(512)
    goal, base = env.goal_q, torch.as_tensor(env.base_poses)
    error = (forward_kinematics(goal, base)[..., -1, :3, 3] - env.target_pos[:, 0]).norm(dim=-1)
    assert float((error < 1e-3).all(1).double().mean()) > 0.97
    assert (goal >= torch.as_tensor(JOINT_LOWER)).all() and (goal <= torch.as_tensor(JOINT_UPPER)).all()
    _, clearance, self_d = env.geometry(goal)
    free = (clearance >= env.config.collision_threshold) & (self_d >= env.config.collision_threshold).all(1)
    assert float(free.double().mean()) > 0.97


def test_goals_do_not_use_the_target_generating_joints() -> None:
    env = _env(256)
    c = env.config
    again = joint_goals(env.q, env.target_pos[:, 0], env.base_poses, c.link_radii, c.collision_threshold)
    torch.testing.assert_close(again, env.goal_q)  # a function of the start and the Cartesian targets only


def test_goal_of_an_episode_does_not_depend_on_its_batch() -> None:
    env = _env(64, seed=3)
    c = env.config
    alone = joint_goals(env.q[5:6], env.target_pos[5:6, 0], env.base_poses, c.link_radii, c.collision_threshold)
    torch.testing.assert_close(alone[0], env.goal_q[5], rtol=0, atol=1e-9)


def test_a_start_that_already_reaches_its_targets_is_its_own_goal() -> None:
    env = _env(64)
    c, base = env.config, torch.as_tensor(env.base_poses)
    at_start = forward_kinematics(env.q, base)[..., -1, :3, 3]
    goal = joint_goals(env.q, at_start, env.base_poses, c.link_radii, c.collision_threshold)
    torch.testing.assert_close(goal, env.q, rtol=0, atol=1e-9)  # nearest the start among the solutions


def test_observation_slots_hold_goal_minus_joints() -> None:
    env = _env(8, observe_joint_motion=True)
    obs, state = env.observe()
    o, s = joint_goal_slots(env.config)
    assert obs.shape[-1] == observation_dim(env.config) == o + 14 and state.shape[-1] == state_dim(env.config) == s + 14
    to_goal = env.goal_q - env.q
    torch.testing.assert_close(obs[:, 0, o:o + 7], to_goal[:, 0])
    torch.testing.assert_close(obs[:, 0, o + 7:o + 14], to_goal[:, 1])
    torch.testing.assert_close(obs[:, 1, o:o + 7], to_goal[:, 1])
    torch.testing.assert_close(state[:, s:s + 14], to_goal.flatten(1))


def test_auto_reset_gives_new_episodes_their_goals_and_reseeding_repeats_them() -> None:
    env = _env(4, max_steps=3)
    for _ in range(3):
        env.step(torch.zeros(4, 2, 7))
    c = env.config
    again = joint_goals(env.q, env.target_pos[:, 0], env.base_poses, c.link_radii, c.collision_threshold)
    torch.testing.assert_close(env.goal_q, again)
    env.reset(seed=11)
    first = (env.q.clone(), env.goal_q.clone())
    env.reset(seed=11)
    torch.testing.assert_close(env.q, first[0]) and torch.testing.assert_close(env.goal_q, first[1])


def test_pool_hands_out_episodes_in_order_across_refills() -> None:
    drawn = []

    def sample(k: int):
        start = sum(drawn)
        drawn.append(k)
        ids = torch.arange(start, start + k, dtype=torch.float64)
        return ids[:, None, None].expand(k, 2, 7), ids.expand(3, 2, 1, k), ids[:, None, None, None].expand(k, 1, 2, 7)

    pool = EpisodePool(sample, lambda q0, targets: q0 + 0.5, size=5)
    got = [pool.take(k) for k in (3, 4, 7)]
    ids = torch.cat([g[0][:, 0, 0] for g in got])
    assert ids.tolist() == list(range(14)) and drawn == [5, 5, 5]
    assert all(torch.equal(g[3], g[0] + 0.5) and torch.equal(g[1][0, 0, 0], g[0][:, 0, 0]) for g in got)


def test_parallel_env_observes_the_goal_and_passes_the_api_test() -> None:
    from pettingzoo.test import parallel_api_test

    env = parallel_env(observe_joint_goal=True)
    parallel_api_test(env, num_cycles=20)
    obs, _ = env.reset(seed=2)
    sim = env.unwrapped.sim
    o = joint_goal_slots(env.unwrapped.config)[0]
    np.testing.assert_allclose(obs["arm_1"][o:o + 7], sim.goal_q[1] - sim.q[1])


def test_track_task_is_refused() -> None:
    with pytest.raises(ValueError, match="observe_joint_goal needs a static task.*track"):
        EnvConfig(task="track", observe_joint_goal=True).validate()
