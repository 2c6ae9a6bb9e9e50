"""The safety cost by hand, in numpy and torch."""

from __future__ import annotations

import numpy as np
import torch

from marl_arms.envs.costs import near_collision, near_collision_of_step

D, MARGIN = 0.02, 0.03
CLEARANCE = np.array([0.20, 0.05, 0.035, 0.02, 0.0, 0.20])
SELF = np.array([[0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.3, 0.026]])


def test_indicator_counts_steps_within_the_margin() -> None:
    np.testing.assert_array_equal(near_collision(CLEARANCE, SELF, D, MARGIN), [0, 0, 1, 1, 1, 1])


def test_numpy_and_torch_agree() -> None:
    ours = near_collision(torch.as_tensor(CLEARANCE), torch.as_tensor(SELF), D, MARGIN)
    assert isinstance(ours, torch.Tensor)
    np.testing.assert_allclose(ours.numpy(), near_collision(CLEARANCE, SELF, D, MARGIN), atol=1e-12)


def test_the_per_step_float_version_equals_the_array_one() -> None:
    """Random steps around the limit (the ParallelEnv's call), with and without obstacle clearances."""
    rng = np.random.default_rng(0)
    clearance, self_d, obstacle = (rng.uniform(0.0, 0.1, shape) for shape in ((2000,), (2000, 2), (2000, 2)))
    for obstacles in (None, obstacle):
        arrays = near_collision(clearance, self_d, D, MARGIN, obstacles)
        floats = [near_collision_of_step(float(clearance[k]), self_d[k].tolist(), D, MARGIN,
                                         None if obstacles is None else obstacles[k].tolist()) for k in range(2000)]
        assert 0 < arrays.sum() < 2000
        np.testing.assert_array_equal(floats, arrays)
