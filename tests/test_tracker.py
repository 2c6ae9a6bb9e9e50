"""The classical tracker (:mod:`marl_arms.tracker`): feed-forward matters, every action mode tracks, bad settings."""

from __future__ import annotations

import json

import pytest

from marl_arms.config import EnvConfig
from marl_arms.controllers import reference_controller, tracker_reference
from marl_arms.evaluation import evaluate
from marl_arms.tracker import resolved_rate_tracker
from trainers.cli import main


@pytest.mark.parametrize("action_mode", ["delta", "task"])
def test_feedforward_is_what_makes_it_track(action_mode: str) -> None:
    """On the same trajectories the tracker stays within 2 mm RMS; without feed-forward it lags by over 5 mm."""
    config = EnvConfig(task="track", action_mode=action_mode, max_steps=60)
    tracking = evaluate(tracker_reference(config).controller, config, 4, seed=10_000)
    lagging = evaluate(tracker_reference(config, feedforward=False).controller, config, 4, seed=10_000)
    assert tracking["tracking_rms_mm"] < 2.0
    assert lagging["tracking_rms_mm"] > 5.0


def test_tracker_reaches_static_targets() -> None:
    config = EnvConfig(max_steps=60)
    assert evaluate(tracker_reference(config).controller, config, 4, seed=10_000)["pos_error_mm_median"] < 1.0


@pytest.mark.parametrize("gain, damping, match", [(0.0, 0.01, "gain"), (1.5, 0.01, "gain"), (0.5, 0.0, "damping")])
def test_bad_tracker_settings_are_errors(gain: float, damping: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        resolved_rate_tracker(EnvConfig(), gain=gain, damping=damping)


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
    assert "--action-mode and --target are for the classical references" in capsys.readouterr().err
