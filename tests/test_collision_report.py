"""``scripts/collision_report.py``: the per-episode collision lines and the summary."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from marl_arms.config import EnvConfig

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "collision_report.py"
spec = importlib.util.spec_from_file_location("collision_report", SCRIPT)
collision_report = importlib.util.module_from_spec(spec)
spec.loader.exec_module(collision_report)


def test_report_lists_colliding_episodes_with_their_steps() -> None:
    clearance = np.full((3, 11), 0.2)
    clearance[1, 2:5] = 0.01  # seed 101: steps 2-4 below D
    clearance[2, 9] = -0.005  # seed 102: step 9
    errors = np.array([[0.001, 0.002], [0.003, 0.004], [0.05, 0.006]])
    text = collision_report.report(clearance, errors, threshold=0.02, seed=100).splitlines()
    assert len(text) == 1 + 2 + 2
    assert text[1].split()[:4] == ["101", "2", "4", "3"] and text[2].split()[:4] == ["102", "9", "9", "1"]
    assert text[2].split()[5] == "-5.0" and text[2].split()[-2:] == ["50.0", "6.0"]
    assert text[3] == "2 of 3 episodes collided; 1 of them within the first 5 steps"


def test_traces_of_a_still_and_a_reckless_controller() -> None:
    config = EnvConfig(max_steps=15)
    still = lambda obs, state: np.zeros((len(obs), 2, 7))  # noqa: E731
    clearance, _ = collision_report.clearance_traces(still, config, 10, seed=0)
    assert clearance.shape == (10, 16) and np.allclose(clearance, clearance[:, :1])  # nothing moves
    rng = np.random.default_rng(0)
    reckless = lambda obs, state: np.sign(rng.normal(size=(len(obs), 2, 7)))  # noqa: E731
    clearance, errors = collision_report.clearance_traces(reckless, config, 40, seed=0)
    assert (clearance < config.collision_threshold).any() and errors.shape == (40, 2)
