"""Shared fixtures: small, fast configurations."""

from __future__ import annotations

import pytest

from marl_arms import parallel_env


@pytest.fixture
def small_env():
    """A ParallelEnv with short episodes."""
    return parallel_env(max_steps=20)
