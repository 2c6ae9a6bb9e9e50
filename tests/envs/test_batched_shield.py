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
