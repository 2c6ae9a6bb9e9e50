"""PettingZoo entry points: ``parallel_env``, ``raw_env`` (AEC) and ``env`` (AEC with the standard wrappers)."""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import parallel_to_aec, wrappers

from marl_arms.envs.parallel_env import DualArmParallelEnv


def parallel_env(config=None, render_mode: str | None = None, **overrides: Any) -> DualArmParallelEnv:
    """The ParallelEnv (see :mod:`marl_arms.envs.parallel_env` for the environment card)."""
    return DualArmParallelEnv(config, render_mode=render_mode, **overrides)


def raw_env(config=None, render_mode: str | None = None, **overrides: Any):
    """The AEC version, via ``parallel_to_aec``."""
    return parallel_to_aec(parallel_env(config, render_mode=render_mode, **overrides))


def env(config=None, render_mode: str | None = None, **overrides: Any):
    """The AEC version with PettingZoo's standard wrappers (order enforcing, bounds checks)."""
    aec = raw_env(config, render_mode=render_mode, **overrides)
    aec = wrappers.AssertOutOfBoundsWrapper(aec)
    return wrappers.OrderEnforcingWrapper(aec)
