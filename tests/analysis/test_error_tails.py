"""``analysis/error_tails.py`` and ``marl_arms.evaluation.metrics.bootstrap_mean_ci``: the tail figures and the
intervals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from analysis import error_tails
from marl_arms.evaluation.episodes import new_record
from marl_arms.evaluation.metrics import bootstrap_mean_ci

ROOT = Path(__file__).resolve().parents[2]


def test_bootstrap_interval_holds_the_mean_narrows_with_more_episodes_and_is_reproducible() -> None:
    rng = np.random.default_rng(1)
    small, large = rng.exponential(2.0, 100), rng.exponential(2.0, 10_000)
    lo, hi = bootstrap_mean_ci(small)
    assert lo < small.mean() < hi
    lo_l, hi_l = bootstrap_mean_ci(large)
    assert lo_l < large.mean() < hi_l and (hi_l - lo_l) < 0.2 * (hi - lo)  # 100x the episodes: ~1/10 the width
    assert bootstrap_mean_ci(small) == (lo, hi)
    assert bootstrap_mean_ci(np.full(50, 3.0)) == (3.0, 3.0)


@pytest.mark.parametrize("values, level, message", [
    (np.zeros(0), 0.95, "non-empty 1-D"), (np.zeros((2, 2)), 0.95, "non-empty 1-D"), (np.ones(3), 1.0, "level"),
])
def test_bootstrap_rejects_bad_input(values, level, message) -> None:
    with pytest.raises(ValueError, match=message):
        bootstrap_mean_ci(values, level)


def hand_record() -> object:
    """Ten episodes: eight at 1 mm, one deadlock (300 / 100 mm, pressed together, high cost), one far collision."""
    rec = new_record(10)
    rec.final_error[:] = 0.001
    rec.final_error[3] = (0.3, 0.1)
    rec.final_error[7] = (0.002, 0.06)
    rec.min_clearance[:] = 0.2
    rec.min_clearance[3], rec.min_clearance[7] = 0.023, 0.01
    rec.collided[7] = True
    rec.cost[3], rec.cost[7] = 90.0, 10.0
    return rec


def test_tail_summary_finds_the_far_episodes_and_their_share() -> None:
    s = error_tails.tail_summary(hand_record(), far_mm=50.0)
    per_episode = np.array([1.0] * 3 + [200.0] + [1.0] * 3 + [31.0] + [1.0] * 2)
    assert s["mean_mm"] == pytest.approx(per_episode.mean())
    assert s["far_episodes"] == 2 and s["far_share_of_mean"] == pytest.approx(231.0 / per_episode.sum())
    assert s["mean_without_far_mm"] == pytest.approx(1.0)
    assert s["far_collided_share"] == 0.5 and s["far_cost_mean"] == 50.0
    assert s["far_min_clearance_median_m"] == pytest.approx((0.023 + 0.01) / 2)
    assert error_tails.tail_summary(hand_record(), far_mm=500.0)["far_episodes"] == 0


def test_tracking_rms_figure_is_the_per_episode_rms() -> None:
    rec = hand_record()
    rec.squared_error_sum[:] = 100 * 0.002**2  # 2 mm at every one of 100 steps
    rec.squared_error_sum[5] = (100 * 0.002**2, 100 * 0.08**2)  # one arm 80 mm off all episode
    s = error_tails.tail_summary(rec, far_mm=50.0, figure="tracking_rms", max_steps=100)
    assert s["far_episodes"] == 1 and s["median_mm"] == pytest.approx(2.0)
    assert s["mean_mm"] == pytest.approx((9 * 2.0 + 41.0) / 10)
    with pytest.raises(ValueError, match="figure must be one of"):
        error_tails.per_arm_error_mm(rec, "rms")


def test_paired_difference_of_a_controller_with_itself_is_zero_and_signs_right() -> None:
    rec, better = hand_record(), hand_record()
    better.final_error[3] = (0.001, 0.001)  # the deadlock solved
    assert error_tails.paired_difference(rec, rec) == {"difference_mm": 0.0, "difference_ci95_mm": [0.0, 0.0]}
    d = error_tails.paired_difference(better, rec)
    assert d["difference_mm"] == pytest.approx(-19.9) and d["difference_ci95_mm"][0] < -19.9 < 0.0


def test_script_runs_on_the_released_policy(capsys) -> None:
    policy = str(ROOT / "results" / "policies" / "main_mappo_reach")
    error_tails.main([policy, policy, "--episodes", "3", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert out[policy]["episodes"] == 3 and out[policy]["difference_mm"] == 0.0


@pytest.mark.parametrize("argv, message", [([], "give at least one run"),
                                           (["results/policies/main_mappo_reach", "--episodes", "0"],
                                            "--episodes must be >= 1, got 0")])
def test_script_rejects_bad_arguments(argv, message, capsys) -> None:
    with pytest.raises(SystemExit):
        error_tails.main(argv)
    assert message in capsys.readouterr().err


def test_markdown_header_names_the_far_threshold_of_its_files() -> None:
    row = {"mean_mm": 2.0, "mean_ci95_mm": [1.0, 3.0], "median_mm": 1.0, "far_episodes": 1, "far_share_of_mean": 0.5,
           "mean_without_far_mm": 1.0, "far_min_clearance_median_m": 0.02, "far_cost_mean": 3.0}
    assert "episodes > 20 mm" in error_tails.markdown({"a": {**row, "far_mm": 20.0}}, {"a": {**row, "far_mm": 20.0}})
    assert "episodes > 50 mm" in error_tails.markdown({"a": row}, {"a": row})  # files written before far_mm was kept
    with pytest.raises(ValueError, match="different --far-mm values"):
        error_tails.markdown({"a": {**row, "far_mm": 20.0}}, {"a": row})
