"""Obstacles in every env view: API compliance (PettingZoo's and Gymnasium's own checks), what the agents observe,
who pays for a contact, and bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

from marl_arms import env, parallel_env
from marl_arms.config import EnvConfig
from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.envs.gym_env import ENV_ID, DualArmJointEnv
from marl_arms.envs.layout_spec import OBS_DIM, OBSTACLE_OBS_SLOTS, STATE_DIM, obstacles_from_state
from marl_arms.envs.simulator import Episode
from marl_arms.robot.obstacle_distance import CoalObstacleChecker

OBSTACLES = {"static_kinds": ["sphere", "capsule"], "moving_kinds": ["sphere"], "moving_motions": ["pass"]}


@pytest.mark.parametrize("task", ["reach", "cross"])
def test_parallel_api_with_obstacles(task):
    parallel_api_test(parallel_env(task=task, max_steps=30, obstacles=OBSTACLES), num_cycles=60)


def test_parallel_seed_with_obstacles():
    parallel_seed_test(lambda: parallel_env(max_steps=20, obstacles=OBSTACLES), num_cycles=40)


def test_aec_api_with_obstacles():
    api_test(env(max_steps=20, obstacles=OBSTACLES), num_cycles=40)


def test_gymnasium_view_with_obstacles():
    check_env(DualArmJointEnv(max_steps=20, obstacles=OBSTACLES), skip_render_check=True)


def test_no_obstacles_keep_the_layouts():
    e = parallel_env()
    obs, _ = e.reset(seed=0)
    assert obs["arm_0"].shape == (OBS_DIM,) and e.state().shape == (STATE_DIM,)
    assert e.sim.obstacles is None and np.isinf(e.sim.obstacle_clearance).all()


def test_state_and_observations_describe_the_obstacles():
    e = parallel_env(max_steps=20, obstacles=OBSTACLES)
    obs, _ = e.reset(seed=4)
    for _ in range(5):
        obs, _, _, _, infos = e.step({a: np.full(7, 0.3, np.float32) for a in e.agents})
    path, t = e.sim.obstacles, e.sim.t
    starts, ends, radii, velocities = obstacles_from_state(e.state(), e.config)
    np.testing.assert_allclose(starts, path.starts[t])
    np.testing.assert_allclose(ends, path.ends[t])
    np.testing.assert_allclose(radii, path.radii)
    np.testing.assert_allclose(velocities, path.velocities[t])
    assert np.abs(velocities[:2]).max() == 0 and np.linalg.norm(velocities[2]) > 0  # static, static, moving
    checker = CoalObstacleChecker(e.config.link_radii, path.at(t))
    reference = checker.distances(e.sim.fk.frames).min(axis=(1, 2))  # per arm, over links and obstacles
    np.testing.assert_allclose(e.sim.obstacle_clearance, reference, atol=1e-12)
    for i, agent in enumerate(e.possible_agents):
        assert infos[agent]["obstacle_clearance"] == pytest.approx(reference[i])
        slots = obs[agent][OBS_DIM:].reshape(3, OBSTACLE_OBS_SLOTS)
        clearances = slots[:, 13]
        assert (np.diff(clearances) >= 0).all()  # nearest first
        assert clearances[0] == pytest.approx(reference[i])
        # the vector between the nearest points is as long as the clearance
        np.testing.assert_allclose(np.linalg.norm(slots[:, 10:13], axis=1), np.abs(clearances), atol=1e-9)
        # positions in the own base frame: back to the world frame they are the state's
        rot, origin = e.sim.base_poses[i, :3, :3], e.sim.base_poses[i, :3, 3]
        world = slots[:, 0:3] @ rot.T + origin
        np.testing.assert_allclose(np.sort(world[:, 0]), np.sort(starts[:, 0]), atol=1e-12)


def test_each_arm_pays_its_own_obstacle_contact():
    """An obstacle placed on arm 0's hand: only arm 0's obstacle terms fire; the inter-arm terms stay shared."""
    e = parallel_env(max_steps=10, obstacles={"static_kinds": ["sphere"]})
    e.reset(seed=1)
    episode = e.sim.episode
    hand = e.sim.ee_pos[0]
    path = episode.obstacles
    path.starts[:], path.ends[:] = hand, hand
    e.reset(options={"episode": Episode(episode.q0, episode.target_q, path)})
    _, _, _, _, infos = e.step({a: np.zeros(7, np.float32) for a in e.agents})
    assert infos["arm_0"]["obstacle_collision"] and not infos["arm_1"]["obstacle_collision"]
    assert infos["arm_0"]["reward/obstacle_collision"] == -10.0 and infos["arm_1"]["reward/obstacle_collision"] == 0
    assert infos["arm_0"]["cost"] == infos["arm_1"]["cost"] == 1.0  # the safety cost is shared


@pytest.mark.parametrize("obstacles, message", [
    ({"static_kinds": ["box"]}, r"obstacles.static_kinds\[0\] must be one of \['sphere', 'capsule'\], got 'box'"),
    ({"radius_range": [-0.1, 0.2]}, "obstacles.radius_range must be finite with 0.0 < lo <= hi"),
    ({"static_kinds": [], "moving_kinds": []}, "at least one static or moving obstacle"),
    ({"wings": 2}, r"unknown obstacles key\(s\) \['wings'\]"),
    ({"moving_kinds": ["sphere"], "moving_motions": []}, "moving_motions needs one motion per moving obstacle"),
])
def test_bad_obstacle_configs_name_the_value(obstacles, message):
    with pytest.raises(ValueError, match=message):
        EnvConfig.from_dict({"obstacles": obstacles})


def test_obstacles_are_refused_on_track_and_terms_without_obstacles():
    with pytest.raises(ValueError, match="task 'track' has none"):
        EnvConfig.from_dict({"task": "track", "obstacles": OBSTACLES})
    with pytest.raises(ValueError, match="rewards.obstacle_collision reads the obstacles' clearance"):
        EnvConfig.from_dict({"rewards": {"obstacle_collision": {"weight": -1.0}}})


def test_episodes_must_fit_the_obstacle_config():
    with_obstacles, without = parallel_env(obstacles=OBSTACLES), parallel_env()
    with_obstacles.reset(seed=0)
    without.reset(seed=0)
    before = with_obstacles.sim.q.copy()
    with pytest.raises(ValueError, match="the episode needs its obstacles"):
        with_obstacles.reset(options={"episode": without.sim.episode})
    np.testing.assert_array_equal(with_obstacles.sim.q, before)  # nothing changed
    with pytest.raises(ValueError, match="episode has obstacles but the env has none"):
        without.reset(options={"episode": with_obstacles.sim.episode})


def test_gym_id_takes_obstacles():
    e = gym.make(ENV_ID, obstacles=OBSTACLES, max_steps=5)
    obs, _ = e.reset(seed=0)
    assert obs.shape == e.observation_space.shape


@pytest.mark.parametrize("change, message", [
    ("base", "overlaps arm_0's base at step 0"),
    ("radius", r"obstacle slot 0 \(sphere\) needs a finite radius > 0 m, got -0.05"),
])
def test_bad_episode_obstacles_are_refused(change, message):
    e = parallel_env(max_steps=10, obstacles={"static_kinds": ["sphere"]})
    e.reset(seed=1)
    episode = e.sim.episode
    path = episode.obstacles
    starts, radii = path.starts.copy(), path.radii.copy()
    if change == "base":
        starts[:] = e.sim.base_poses[0, :3, 3]
    else:
        radii[0] = -0.05
    bad = type(path)(path.kinds, starts, starts.copy(), radii, path.velocities, path.moving)
    before = e.sim.q.copy()
    with pytest.raises(ValueError, match=message):
        e.reset(options={"episode": Episode(episode.q0, episode.target_q, bad)})
    np.testing.assert_array_equal(e.sim.q, before)


def test_the_in_loop_filter_keeps_the_arms_off_static_obstacles():
    """Shielded training's filter: random full-speed actions touch a static obstacle in many envs, behind the filter
    in none (the obstacles are limits of its projection)."""
    config = EnvConfig(max_steps=30, obstacles={"static_kinds": ["sphere", "sphere", "capsule"]})
    touched = {}
    for margin in (None, 0.003):
        e = BatchedDualArmEnv(config, 128, seed=3, safety_filter_margin=margin)
        g = torch.Generator().manual_seed(0)
        count = torch.zeros(128, dtype=torch.bool)
        for _ in range(29):
            step = e.step(torch.rand(128, 2, 7, generator=g) * 2 - 1)
            count |= step.info["obstacle_collision"].any(-1)
        touched[margin] = int(count.sum())
    assert touched[None] > 20 and touched[0.003] == 0
