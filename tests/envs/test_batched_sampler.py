"""The episode sampler of :mod:`marl_arms.envs.batched_sampler` is the batched env's reset distribution."""

from __future__ import annotations

from unittest import mock

import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.envs.batched_sampler import EpisodeSampler
from marl_arms.envs.tasks import is_collision_free
from marl_arms.robot.geometry import DualArmGeometry


@pytest.mark.parametrize("task, close_start_share", [("reach", 0.0), ("reach", 0.5), ("cross", 0.0), ("track", 0.0)])
def test_a_seeded_sampler_draws_the_envs_episodes(task: str, close_start_share: float) -> None:
    config = EnvConfig(task=task, max_steps=8)
    env = BatchedDualArmEnv(config, 16, dtype=torch.float64, seed=5, close_start_share=close_start_share,
                            close_start_clearance=0.06)
    sampler = EpisodeSampler(config, DualArmGeometry.from_config(config, torch.float64), None, close_start_share, 0.06)
    sampler.generator.manual_seed(5)
    q0, targets, target_q = sampler.sample(16)
    steps = 1 if task != "track" else config.max_steps + 1
    assert q0.shape == (16, 2, 7) and targets.shape == (3, 2, steps, 16) and target_q.shape == (16, steps, 2, 7)
    assert torch.equal(q0, env.q) and torch.equal(targets.permute(3, 2, 1, 0), env.target_pos)
    geometry = DualArmGeometry.from_config(config, torch.float64)
    for q in (q0, target_q.flatten(0, 1)):
        _, clearance, self_d = geometry(q)
        assert is_collision_free(clearance, self_d, config.collision_threshold).all()


def test_every_geometry_call_of_a_reset_goes_through_the_envs_geometry() -> None:
    """``benchmarks.bench_reset`` counts a reset's rejection-sampling rounds by wrapping the env's ``_geometry``."""
    env = BatchedDualArmEnv(None, 64, seed=0, close_start_share=1.0, close_start_clearance=0.05)
    with mock.patch.object(env, "_geometry", wraps=env._geometry) as geometry:
        env.reset_envs(torch.arange(64))
    assert geometry.call_count >= 3  # the targets' rounds, the starts' rounds, and the new rows' distances
