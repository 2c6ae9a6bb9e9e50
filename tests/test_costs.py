"""The safety cost's two shapes, by hand, in numpy and torch."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.costs import near_collision, near_collision_hinge, safety_cost

D, MARGIN = 0.02, 0.03
CLEARANCE = np.array([0.20, 0.05, 0.035, 0.02, 0.0, 0.20])
SELF = np.array([[0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.3, 0.026]])


def test_indicator_counts_steps_within_the_margin() -> None:
    np.testing.assert_array_equal(near_collision(CLEARANCE, SELF, D, MARGIN), [0, 0, 1, 1, 1, 1])


def test_hinge_rises_linearly_from_the_margin_to_d() -> None:
    # d = 0.20, 0.05 (the margin's edge), 0.035 (half-way), D, below D, a self distance 0.006 above D
    np.testing.assert_allclose(near_collision_hinge(CLEARANCE, SELF, D, MARGIN), [0, 0, 0.5, 1, 1, 0.8], atol=1e-12)


@pytest.mark.parametrize("shape", ["indicator", "hinge"])
def test_numpy_and_torch_agree(shape: str) -> None:
    ours = safety_cost(shape, torch.as_tensor(CLEARANCE), torch.as_tensor(SELF), D, MARGIN)
    assert isinstance(ours, torch.Tensor)
    np.testing.assert_allclose(ours.numpy(), safety_cost(shape, CLEARANCE, SELF, D, MARGIN), atol=1e-12)
