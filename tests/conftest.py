"""Shared fixtures: small, fast configurations."""

from __future__ import annotations

import os

import pytest
import torch

from marl_arms import parallel_env


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist (``-n auto``, the README's test command) each worker gets one torch thread: the workers
    already fill the cores, and more threads per worker would only contend for them."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        torch.set_num_threads(1)


@pytest.fixture
def small_env():
    """A ParallelEnv with short episodes."""
    return parallel_env(max_steps=20)
