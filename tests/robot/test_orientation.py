"""Orientation errors (:mod:`marl_arms.robot.orientation`) and pose targets in the env and the evaluation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.controllers import tracker_reference
from marl_arms.envs.parallel_env import DualArmParallelEnv
from marl_arms.evaluation.episodes import evaluate
from marl_arms.robot.orientation import rotation_error, rotation_matrix, rotation_vector


def _about(axis: list[float], angle: float) -> np.ndarray:
    """Hand-written rotation about a unit axis (Rodrigues: I + sin θ K + (1 - cos θ) K²). Shape: (3, 3)."""
    x, y, z = np.asarray(axis) / np.linalg.norm(axis)
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


@pytest.mark.parametrize("angle", [0.0, 1e-7, 0.3, 2.0, math.pi - 1e-6, math.pi])
def test_geodesic_angle_of_a_hand_computed_pair(angle: float) -> None:
    """A hand rotated about z by 90° and its target rotated a further ``angle`` about the hand's own x axis: the
    error is ``angle`` (world axis: the hand's x axis, i.e. the world y axis), near and at π included."""
    hand = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90° about z: its x axis is world y
    target = hand @ _about([1, 0, 0], angle)
    error = rotation_error(target, hand)
    assert np.linalg.norm(error) == pytest.approx(angle, abs=1e-9)
    if 0.0 < angle:
        np.testing.assert_allclose(np.abs(error / np.linalg.norm(error)), [0.0, 1.0, 0.0], atol=1e-6)
    torch.testing.assert_close(rotation_error(torch.as_tensor(target), torch.as_tensor(hand)).norm(),
                               torch.tensor(angle, dtype=torch.float64), atol=1e-9, rtol=0)


def test_no_wrap_around_where_euler_angles_jump() -> None:
    """Two rotations 2° apart across yaw = ±180° (Euler angles differ by ~358°): the error is 2°."""
    a, b = _about([0, 0, 1], math.radians(179.0)), _about([0, 0, 1], math.radians(-179.0))
    assert math.degrees(np.linalg.norm(rotation_error(a, b))) == pytest.approx(2.0, abs=1e-9)


def test_rotation_vector_inverts_rotation_matrix() -> None:
    rng = np.random.default_rng(0)
    vectors = rng.normal(size=(200, 3))
    vectors *= (rng.uniform(0, math.pi - 1e-3, (200, 1)) / np.linalg.norm(vectors, axis=1, keepdims=True))
    np.testing.assert_allclose(rotation_vector(rotation_matrix(vectors)), vectors, atol=1e-9)


def test_pose_target_observations_and_infos() -> None:
    env = DualArmParallelEnv(EnvConfig(target="pose", max_steps=10))
    obs, infos = env.reset(seed=2)
    assert obs["arm_0"].shape == (44,) and env.state().shape == (43,)
    assert env.observation_space("arm_0").shape == (44,)
    _, _, _, _, infos = env.step({a: np.zeros(7) for a in env.agents})
    angle = infos["arm_0"]["orient_error"]
    assert 0.0 < angle <= math.pi and "reward/orientation_error" in infos["arm_0"]
    # slots 38-40: the rotation error in the arm's base frame, of the geodesic angle
    assert np.linalg.norm(env.sim.observations()[0, 38:41]) == pytest.approx(angle, abs=1e-9)


def test_position_targets_keep_the_old_layout() -> None:
    env = DualArmParallelEnv(EnvConfig())
    obs, infos = env.reset(seed=2)
    assert obs["arm_0"].shape == (38,) and env.state().shape == (37,) and "orient_error" not in infos["arm_0"]


def test_evaluation_reports_orientation() -> None:
    config = EnvConfig(target="pose", task="track", max_steps=30)
    metrics = evaluate(tracker_reference(config).controller, config, 3, seed=10_000)
    for key in ("orient_error_deg_mean", "orient_error_deg_median", "orient_error_deg_p95", "success_rate_pose",
                "tracking_orient_rms_deg"):
        assert key in metrics and key in metrics["per_arm"]["arm_0"]
    assert metrics["tracking_orient_rms_deg"] < 2.0 and metrics["success_rate_pose"] > 0.5


def test_bad_target_is_an_error() -> None:
    with pytest.raises(ValueError, match="target"):
        EnvConfig.from_dict({"target": "orientation"})
