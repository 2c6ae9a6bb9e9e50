"""Observation helpers of :mod:`marl_arms.envs.simulator`: the fine error and the affine observation map."""

from __future__ import annotations

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs.simulator import AFFINE_OBS_DIM, STATE_DIM, fine_error, near_contact, observation_map


def test_near_contact_is_linear_around_the_threshold_and_saturates() -> None:
    clearance = np.array([-0.5, 0.0, 0.01, 0.02, 0.025, 0.04, 0.3])
    out = near_contact(clearance, threshold=0.02, scale=0.02)
    np.testing.assert_allclose(out, [-1.0, -1.0, -0.5, 0.0, 0.25, 1.0, 1.0], atol=1e-12)
    torch.testing.assert_close(near_contact(torch.as_tensor(clearance), 0.02, 0.02), torch.as_tensor(out))


def test_fine_error_magnifies_within_radius_and_is_a_direction_beyond() -> None:
    error = np.array([[0.002, -0.001, 0.0], [0.0, 0.3, -0.4], [0.0, 0.0, 0.0]])
    out = fine_error(error, radius=0.01)
    np.testing.assert_allclose(out[0], [0.2, -0.1, 0.0])
    np.testing.assert_allclose(out[1], [0.0, 0.6, -0.8])
    np.testing.assert_array_equal(out[2], 0.0)
    torch.testing.assert_close(fine_error(torch.as_tensor(error), radius=0.01), torch.as_tensor(out))


def test_observation_map_is_a_rigid_change_of_frame() -> None:
    poses = EnvConfig().resolved_base_poses()
    matrix, offset = observation_map(poses)
    assert matrix.shape == (2, AFFINE_OBS_DIM, STATE_DIM) and offset.shape == (2, AFFINE_OBS_DIM)
    for i in range(2):
        for start in (14, 17, 20, 23, 26, 31):  # each 3-D slot reads one 3-D block through a rotation
            block = matrix[i, start:start + 3]
            cols = np.flatnonzero(np.abs(block).sum(0))
            assert len(cols) == 3
            rot = block[:, cols]
            np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
        # the own base origin maps onto 0 and the world origin onto -R^T t
        np.testing.assert_allclose(offset[i, 20:23], -poses[i, :3, :3].T @ poses[i, :3, 3])
        np.testing.assert_array_equal(offset[i, 23:26], 0.0)  # a direction has no offset
