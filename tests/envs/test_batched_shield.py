"""The in-the-loop shield of :mod:`marl_arms.envs.batched_shield` is the batched env's safety filter."""

from __future__ import annotations

import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs import batched_env, batched_sampler, batched_shield
from marl_arms.envs.batched_actions import ActionMap
from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.envs.batched_shield import BatchedShield
from marl_arms.robot import geometry, torch_fk
from marl_arms.robot.geometry import DualArmGeometry
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER
from marl_arms.robot.obstacle_distance import link_segments
from marl_arms.robot.obstacles import ObstacleBatch


@pytest.mark.parametrize("action_mode", ["delta", "absolute", "task"])
def test_a_shield_of_its_own_parts_makes_the_envs_choice(action_mode: str) -> None:
    config = EnvConfig(action_mode=action_mode)
    env = BatchedDualArmEnv(config, 64, dtype=torch.float64, seed=1, close_start_share=1.0,
                            close_start_clearance=0.04, safety_filter_margin=0.003)
    arms = DualArmGeometry.from_config(config, torch.float64)
    shield = BatchedShield(arms, ActionMap(config, 64, arms.fk, torch.float64, torch.device("cpu")),
                           config.collision_threshold)
    actions = torch.sign(torch.randn(64, 2, 7, generator=torch.Generator().manual_seed(0), dtype=torch.float64))
    current = (env.clearance, env.self_distance)
    safe, changed = shield.shield_actions(env._q, current, actions, 0.003)
    ours, theirs = (safe, changed), env.shield_actions(actions)
    assert changed.any() and all(torch.equal(a, b) for a, b in zip(ours, theirs))
    if action_mode != "task":
        for a, b in zip(shield.filter_actions(env._q, current, actions, 0.003), env.filter_actions(actions)):
            assert torch.equal(a, b)


def test_the_parts_names_stay_importable_from_the_batched_env() -> None:
    assert batched_env.check_close_starts is batched_sampler.check_close_starts
    assert batched_env.check_training_filter is batched_shield.check_training_filter
    assert batched_env.TorchDualArmFK is torch_fk.TorchDualArmFK
    assert batched_env.COLLISION_BACKENDS is geometry.COLLISION_BACKENDS


@pytest.mark.parametrize("action_mode", ["delta", "absolute", "task"])
def test_the_shield_passes_the_obstacles_on_in_every_action_mode(action_mode: str) -> None:
    config = EnvConfig(action_mode=action_mode)
    arms = DualArmGeometry.from_config(config, torch.float64)
    shield = BatchedShield(arms, ActionMap(config, 64, arms.fk, torch.float64, torch.device("cpu")),
                           config.collision_threshold)
    g = torch.Generator().manual_seed(2)
    q = torch.as_tensor(JOINT_LOWER) + torch.as_tensor(JOINT_UPPER - JOINT_LOWER) * torch.rand(
        64, 2, 7, generator=g, dtype=torch.float64)
    ends = link_segments(arms.fk, q)[1]  # (64, 2, 3, 3)
    near = ObstacleBatch.spheres(ends[:, :, 2] + 0.12, torch.full((64, 2), 0.04, dtype=torch.float64))  # by the hands
    actions = torch.sign(torch.randn(64, 2, 7, generator=g, dtype=torch.float64))
    qj, current = q.permute(2, 1, 0), arms(q)[1:]
    plain, changed = shield.shield_actions(qj, current, actions, 0.003)
    safe, changed_near = shield.shield_actions(qj, current, actions, 0.003, None, near)
    assert (changed_near >= changed).all() and changed_near.sum() > changed.sum()  # the obstacles are limits too
    unchanged = ~changed_near
    assert torch.equal(safe[unchanged], actions[unchanged])
    if action_mode != "task":
        filtered, _, changed_f = shield.filter_actions(qj, current, actions, 0.003, near)
        assert torch.equal(filtered, safe) and torch.equal(changed_f, changed_near)
