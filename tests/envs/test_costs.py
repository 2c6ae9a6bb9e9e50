"""The safety cost by hand, in numpy and torch."""

from __future__ import annotations

import numpy as np
import torch

from marl_arms.envs.costs import near_collision

D, MARGIN = 0.02, 0.03
CLEARANCE = np.array([0.20, 0.05, 0.035, 0.02, 0.0, 0.20])
SELF = np.array([[0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.3, 0.026]])


def test_indicator_counts_steps_within_the_margin() -> None:
    np.testing.assert_array_equal(near_collision(CLEARANCE, SELF, D, MARGIN), [0, 0, 1, 1, 1, 1])


def test_numpy_and_torch_agree() -> None:
    ours = near_collision(torch.as_tensor(CLEARANCE), torch.as_tensor(SELF), D, MARGIN)
    assert isinstance(ours, torch.Tensor)
    np.testing.assert_allclose(ours.numpy(), near_collision(CLEARANCE, SELF, D, MARGIN), atol=1e-12)
