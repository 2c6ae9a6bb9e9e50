"""The classical tracker (:mod:`marl_arms.tracker`): feed-forward matters, every action mode tracks, bad settings."""

from __future__ import annotations

import pytest

from marl_arms.config import EnvConfig
from marl_arms.controllers import reference_controller, tracker_reference
from marl_arms.evaluation import evaluate
from marl_arms.tracker import resolved_rate_tracker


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
