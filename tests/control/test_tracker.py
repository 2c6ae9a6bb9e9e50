"""The classical tracker (:mod:`marl_arms.control.tracker`): feed-forward matters, every action mode tracks, bad
settings."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.controllers import reference_controller, tracker_reference
from marl_arms.control.ik import dls_step, geometric_jacobian
from marl_arms.control.tracker import HALF_RANGE, MID, limit_weights, resolved_rate_tracker, weighted_dls_step
from marl_arms.evaluation.episodes import evaluate
from marl_arms.robot.kinematics import forward_kinematics
from trainers.cli import main


@pytest.mark.parametrize("action_mode", ["delta", "task"])
def test_feedforward_is_what_makes_it_track(action_mode: str) -> None:
    """On the same trajectories the tracker stays within 2 mm RMS; without feed-forward it lags by over 5 mm."""
    config = EnvConfig(task="track", action_mode=action_mode, max_steps=60)
    tracking = evaluate(tracker_reference(config).controller, config, 4, seed=10_000)
    lagging = evaluate(tracker_reference(config, kind="tracker_no_feedforward").controller, config, 4, seed=10_000)
    assert tracking["tracking_rms_mm"] < 2.0
    assert lagging["tracking_rms_mm"] > 5.0


def test_tracker_reaches_static_targets() -> None:
    config = EnvConfig(max_steps=60)
    assert evaluate(tracker_reference(config).controller, config, 4, seed=10_000)["pos_error_mm_median"] < 1.0


BAD_SETTINGS = [(0.0, 0.01, 1.0, "gain"), (1.5, 0.01, 1.0, "gain"), (0.5, 0.0, 1.0, "damping"),
                (0.5, 0.01, -1.0, "limit_gain")]


@pytest.mark.parametrize("gain, damping, limit_gain, match", BAD_SETTINGS)
def test_bad_tracker_settings_are_errors(gain: float, damping: float, limit_gain: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        resolved_rate_tracker(EnvConfig(), gain=gain, damping=damping, limit_gain=limit_gain)


def test_reference_controller_names() -> None:
    assert reference_controller("tracker", task="track", action_mode="task").env_config.action_mode == "task"
    with pytest.raises(ValueError, match="unknown reference controller 'pid'"):
        reference_controller("pid")


def test_cli_evaluates_the_tracker_with_pose_targets(tmp_path) -> None:
    out = tmp_path / "tracker.json"
    assert main(["eval", "--kind", "tracker", "--task", "track", "--action-mode", "task", "--target", "pose",
                 "--episodes", "2", "--json", str(out)]) == 0
    metrics = json.loads(out.read_text())
    assert metrics["controller"] == "tracker" and metrics["tracking_rms_mm"] < 2.0
    assert metrics["tracking_orient_rms_deg"] < 2.0


def test_cli_refuses_action_mode_for_a_trained_run(tmp_path, capsys) -> None:
    assert main(["eval", str(tmp_path), "--action-mode", "task"]) == 2
    assert "--action-mode, --target, --obstacles and --dynamics are for the classical references" in \
        capsys.readouterr().err


def test_limit_weights_load_only_the_joints_heading_for_a_limit() -> None:
    mid, half = torch.as_tensor(MID), torch.as_tensor(HALF_RANGE)
    q = torch.stack([mid, mid + 0.95 * half])  # mid-range; every joint near its upper limit
    up = torch.ones(2, 7, dtype=torch.float64)
    one = torch.ones(7, dtype=torch.float64)
    weights = limit_weights(q, up, 1.0)
    torch.testing.assert_close(weights[0], one)  # ∂H/∂q = 0 at mid-range
    assert torch.all(weights[1] > 10.0)  # heading for the upper limit
    torch.testing.assert_close(limit_weights(q, -up, 1.0)[1], one)  # moving away: unweighted


def test_weighted_step_moves_a_heavy_joint_less_and_still_makes_the_step() -> None:
    q = torch.as_tensor(MID + HALF_RANGE * np.array([0.3, -0.4, 0.2, 0.5, -0.3, 0.4, 0.1]))[None]
    frames = forward_kinematics(q)
    jac = geometric_jacobian(frames)[:, :3]
    step = torch.tensor([[0.01, -0.005, 0.004]], dtype=torch.float64)
    plain = dls_step(jac, step, 1e-4)
    torch.testing.assert_close(weighted_dls_step(jac, step, 1e-4, torch.ones(1, 7, dtype=torch.float64)), plain)
    heavy = torch.ones(1, 7, dtype=torch.float64)
    heavy[0, 1] = 100.0
    weighted = weighted_dls_step(jac, step, 1e-4, heavy)
    assert abs(weighted[0, 1]) < 0.1 * abs(plain[0, 1])
    torch.testing.assert_close((jac @ weighted[..., None])[..., 0], step, atol=1e-6, rtol=0)


def test_limit_weighting_keeps_the_tracker_out_of_a_joint_limit() -> None:
    """Episode 10,567: without the weights arm_1 runs into a joint limit and falls ~27 mm RMS behind."""
    config = EnvConfig(task="track")
    plain = evaluate(tracker_reference(config, kind="tracker_plain").controller, config, 1, seed=10_567)
    weighted = evaluate(tracker_reference(config).controller, config, 1, seed=10_567)
    assert plain["tracking_rms_mm"] > 10.0
    assert weighted["tracking_rms_mm"] < 1.0
