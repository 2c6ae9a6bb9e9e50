"""The braking filter of torque-driven arms: no contact behind it where a reckless controller collides, safe steps
unchanged, and what it does not cover refused by name."""

from __future__ import annotations

import numpy as np
import pytest

from marl_arms.config import EnvConfig
from marl_arms.evaluation.episodes import evaluate
from marl_arms.safety.braking_filter import BrakingFilter
from marl_arms.safety.filter import evaluate_with_filter

TORQUE = EnvConfig(dynamics="torque", observe_joint_motion=True, max_steps=25)


def bang_bang(seed: int):
    """Every joint at full speed in a random direction, redrawn each step."""
    rng = np.random.default_rng(seed)
    return lambda obs, state: np.sign(rng.normal(size=(len(obs), 2, 7)))


@pytest.mark.slow
def test_no_contact_behind_the_filter_where_the_reckless_controller_collides() -> None:
    alone = evaluate(bang_bang(0), TORQUE, episodes=12, seed=3)
    behind = evaluate_with_filter(bang_bang(0), TORQUE, episodes=12, seed=3)
    assert alone["collision_rate"] + alone["self_collision_rate"] > 0
    assert behind["collision_rate"] == 0 and behind["self_collision_rate"] == 0
    assert behind["min_clearance_m"] >= TORQUE.collision_threshold
    assert 0 < behind["safety_filter_interventions"] < 1


def test_safe_steps_pass_unchanged() -> None:
    f = BrakingFilter(TORQUE)
    q = np.tile(np.array([0.3, 0.2, 0.0, 0.8, 0.0, 0.3, 0.0]), (1, 2, 1))
    q[0, 1, 0] = -0.3
    actions = np.full((1, 2, 7), 0.01)
    out, intervened = f(q, np.zeros_like(q), actions, np.array([True]))
    assert not intervened.any() and np.array_equal(out, actions)


@pytest.mark.parametrize("config, message", [
    (EnvConfig(), "the braking filter is for dynamics 'torque'.*got 'kinematic'"),
    (EnvConfig(dynamics="torque", observe_joint_motion=True, action_mode="task"), "joint actions.*got 'task'"),
    (EnvConfig(dynamics="torque", observe_joint_motion=True,
               obstacles={"static_kinds": ["sphere"]}), "does not cover obstacles yet"),
])
def test_what_it_does_not_cover_is_refused(config: EnvConfig, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        BrakingFilter(config)


def test_bad_settings_and_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="braking_steps must be an integer >= 1, got 0"):
        BrakingFilter(TORQUE, braking_steps=0)
    with pytest.raises(ValueError, match=r"margin must be a number in \[0, 0.1\] m"):
        BrakingFilter(TORQUE, margin=-1.0)
    with pytest.raises(ValueError, match=r"q, qd and actions must all have shape \(E, 2, 7\)"):
        BrakingFilter(TORQUE)(np.zeros((2, 2, 7)), np.zeros((2, 2, 7)), np.zeros((3, 2, 7)), np.ones(2, bool))
