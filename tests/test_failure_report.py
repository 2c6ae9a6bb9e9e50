"""``scripts/failure_report.py``: failed episodes, their lagging arm, and whether it stalled."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from marl_arms.config import EnvConfig

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "failure_report.py"
spec = importlib.util.spec_from_file_location("failure_report", SCRIPT)
failure_report = importlib.util.module_from_spec(spec)
spec.loader.exec_module(failure_report)


def test_report_names_the_lagging_arm_and_tells_stalled_from_closing() -> None:
    steps = np.linspace(0.0, 1.0, 21)[:, None]
    errors = np.zeros((4, 21, 2))
    errors[0] = 0.2 * (1 - steps) + 0.001  # seed 50: both arms reach
    errors[1, :, 0] = 0.001
    errors[1, :, 1] = np.maximum(0.2 * (1 - 2 * steps[:, 0]), 0.05)  # seed 51: arm 1 stuck at 50 mm from 40 % on
    errors[2, :, 0] = 0.3 * (1 - steps[:, 0]) + 0.02  # seed 52: arm 0 still closing, 20 mm off at the end
    errors[2, :, 1] = 0.005
    errors[3] = 0.002  # seed 53: both reach but collided
    collided = np.array([False, False, False, True])
    text = failure_report.report(errors, collided, success_threshold=0.01, seed=50).splitlines()
    assert len(text) == 1 + 3 + 1
    assert text[1].split()[:2] == ["51", "1"] and text[1].endswith("stalled")
    assert text[2].split()[:2] == ["52", "0"] and not text[2].endswith("stalled")
    assert text[2].split()[-2:] == ["5.0", "no"]
    assert text[3].split()[0] == "53" and text[3].split()[-1] == "yes"
    assert text[4] == ("3 of 4 episodes failed; in 3 of them the other arm ended within 10 mm; 1 lagging arms "
                       "stalled over the last 30 % of the episode")


def test_a_still_controller_stalls_every_failed_episode() -> None:
    config = EnvConfig(max_steps=10)
    still = lambda obs, state: np.zeros((len(obs), 2, 7))  # noqa: E731
    errors, collided = failure_report.error_traces(still, config, 6, seed=0)
    assert errors.shape == (6, 11, 2) and not collided.any() and np.allclose(errors, errors[:, :1])
    summary = failure_report.report(errors, collided, 0.01, seed=0).splitlines()[-1]
    failed = int(summary.split()[0])
    assert failed > 0 and summary.endswith(f"{failed} lagging arms stalled over the last 30 % of the episode")
