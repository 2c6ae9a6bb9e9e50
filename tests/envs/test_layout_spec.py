"""The observation and state layout of :mod:`marl_arms.envs.layout_spec`: the slots, the fine error, the near-contact
clearance and the affine observation map, and the simulator following it."""

from __future__ import annotations

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs import layout_spec, simulator
from marl_arms.envs.layout_spec import (
    AFFINE_OBS_DIM,
    OBSERVATION_INDEX,
    STATE_CLEARANCE,
    STATE_DIM,
    STATE_ERRORS,
    STATE_HANDS,
    STATE_JOINTS,
    STATE_SEPARATION,
    STATE_TARGETS,
    STATE_TIME_LEFT,
    fine_error,
    near_contact,
    observation_dim,
    observation_map,
    state_dim,
)
from marl_arms.envs.simulator import DualArmSim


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


def test_the_observation_index_reads_the_documented_state_slots() -> None:
    """Agent i's affine slots (the env card's table) from the state's blocks."""
    for i, j in ((0, 1), (1, 0)):
        expected = [*range(7 * i, 7 * i + 7), *range(7 * j, 7 * j + 7), *range(14 + 3 * i, 17 + 3 * i),
                    *range(14 + 3 * j, 17 + 3 * j), *range(20 + 3 * i, 23 + 3 * i), *range(26 + 3 * i, 29 + 3 * i),
                    *range(20 + 3 * j, 23 + 3 * j), 32, 33, 34, 35, 36]
        assert OBSERVATION_INDEX[i].tolist() == expected


def test_the_simulator_writes_its_state_at_the_layout_slots() -> None:
    config = EnvConfig(max_steps=10)
    sim = DualArmSim(config)
    sim.reset(sim.sample_episode(np.random.default_rng(0)))
    sim.step(np.full((2, 7), 0.3))
    state, target = sim.state(), sim.current_target()
    np.testing.assert_array_equal(state[STATE_JOINTS:STATE_JOINTS + 14], sim.q.reshape(-1))
    np.testing.assert_array_equal(state[STATE_TARGETS:STATE_TARGETS + 6], target.reshape(-1))
    np.testing.assert_array_equal(state[STATE_HANDS:STATE_HANDS + 6], sim.ee_pos.reshape(-1))
    np.testing.assert_array_equal(state[STATE_ERRORS:STATE_ERRORS + 6], (target - sim.ee_pos).reshape(-1))
    assert state[STATE_CLEARANCE] == sim.clearance and state[STATE_TIME_LEFT] == 1.0 - 1 / config.max_steps
    np.testing.assert_array_equal(state[STATE_SEPARATION:STATE_SEPARATION + 3], sim.separation)
    assert len(state) == state_dim(config) == STATE_DIM and sim.observations().shape == (2, observation_dim(config))


def test_the_layout_names_stay_importable_from_the_simulator() -> None:
    for name in ("AFFINE_OBS_DIM", "OBS_DIM", "STATE_DIM", "POSE_SLOTS", "JOINT_MOTION_SLOTS", "SEPARATION_SLOT",
                 "CLEARANCE_SLOT", "ERROR_SLOT", "OBSERVATION_INDEX", "observation_dim", "state_dim",
                 "joint_motion_slots", "observation_map", "fine_error", "near_contact"):
        assert getattr(simulator, name) is getattr(layout_spec, name), name
