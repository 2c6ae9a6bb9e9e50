"""Evaluation on the coal ParallelEnv: metric definitions, determinism, one-shot controllers and the GIF."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from marl_arms.config import EnvConfig
from marl_arms.control.controllers import ik_reference, one_shot_controller
from marl_arms.evaluation.episodes import evaluate, format_table, run_episodes
from marl_arms.evaluation.gif import render_gif
from marl_arms.evaluation.metrics import paper_accuracy, summarise_errors

CONFIG = EnvConfig(max_steps=10)


def still(obs: np.ndarray, state: np.ndarray) -> np.ndarray:
    """A controller that never moves. Shape: (E, 2, 7)."""
    return np.zeros((obs.shape[0], 2, 7))


def test_paper_accuracy_is_cosine_from_shoulder() -> None:
    origin = np.array([0.0, 0.0, 1.0])
    assert paper_accuracy(np.array([1.0, 0, 1]), np.array([2.0, 0, 1]), origin) == pytest.approx(1.0, abs=1e-9)
    assert abs(paper_accuracy(np.array([1.0, 0, 1]), np.array([0.0, 3, 1]), origin)) < 1e-12


def test_summarise_errors_in_mm() -> None:
    out = summarise_errors(np.array([0.0005, 0.003, 0.008, 0.02]))
    assert out["pos_error_mm_mean"] == np.mean([0.5, 3, 8, 20])
    assert (out["success_rate_1mm"], out["success_rate_5mm"], out["success_rate_10mm"]) == (0.25, 0.5, 0.75)


def test_still_controller_metrics_match_env() -> None:
    rec = run_episodes(still, CONFIG, episodes=3, seed=7)
    metrics = evaluate(still, CONFIG, episodes=3, seed=7)
    assert metrics["motion_cost_rad_per_episode"] == 0.0
    assert metrics["joint_clips_per_episode"] == 0.0
    np.testing.assert_allclose(metrics["pos_error_mm_mean"], rec.final_error.mean() * 1000)
    assert metrics["collision_rate"] == float((rec.min_clearance < CONFIG.collision_threshold).mean())
    assert "tracking_rms_mm" not in metrics and "final error mean" in format_table(metrics)


def test_same_seeds_same_metrics_and_batches_agree() -> None:
    one = run_episodes(still, CONFIG, episodes=4, seed=3, batch=4)
    two = run_episodes(still, CONFIG, episodes=4, seed=3, batch=3)
    np.testing.assert_array_equal(one.final_error, two.final_error)


def test_one_shot_controller_reaches_given_q_and_resolves_only_moved_rows() -> None:
    calls: list[int] = []

    def solver(targets: np.ndarray, q: np.ndarray) -> np.ndarray:
        calls.append(len(targets))
        return np.full_like(q, 0.3)

    metrics = evaluate(one_shot_controller(solver, CONFIG), CONFIG, episodes=2, seed=0)
    assert calls == [2]  # reach: one solve per episode (both rows on the first step)
    assert metrics["motion_cost_rad_per_episode"] > 0


def test_ik_reference_tracks() -> None:
    loaded = ik_reference(EnvConfig(max_steps=5), task="track")  # a collision-aware IK solve per step: ~0.4 s each
    metrics = evaluate(loaded.controller, loaded.env_config, episodes=1, seed=0)
    assert metrics["task"] == "track" and metrics["tracking_rms_mm"] < 200


def test_render_gif_has_all_frames(tmp_path: Path) -> None:
    path = render_gif(still, CONFIG, tmp_path / "ep.gif", episodes=2, seed=0, stride=5)
    with Image.open(path) as gif:
        assert gif.n_frames == 2 * 3  # steps 0, 5 and 10 of each episode
        assert gif.size[0] > 100
