"""The braking filter of torque-driven arms: no contact behind it where a reckless controller collides, safe steps
unchanged, and what it does not cover refused by name."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.evaluation.episodes import evaluate
from marl_arms.robot.kinematics import forward_kinematics
from marl_arms.robot.obstacles import ObstacleBatch
from marl_arms.safety.braking_filter import BrakingFilter
from marl_arms.safety.filter import evaluate_with_filter

TORQUE = EnvConfig(dynamics="torque", observe_joint_motion=True, max_steps=25)
STATIC = {"static_kinds": ["sphere", "sphere", "capsule"], "radius_range": [0.03, 0.06],
          "capsule_length_range": [0.1, 0.3]}
"""``configs/obstacles/static.yaml``'s scenario."""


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


@pytest.mark.slow
def test_no_obstacle_contact_behind_the_filter_where_the_reckless_controller_touches_them() -> None:
    config = EnvConfig.from_dict({**TORQUE.to_dict(), "obstacles": STATIC})
    alone = evaluate(bang_bang(0), config, episodes=12, seed=3)
    behind = evaluate_with_filter(bang_bang(0), config, episodes=12, seed=3)
    assert alone["obstacle_collision_rate"] > 0 and alone["any_contact_rate"] > alone["obstacle_collision_rate"] / 2
    assert behind["any_contact_rate"] == 0 and behind["min_obstacle_clearance_m"] >= config.collision_threshold
    assert 0 < behind["safety_filter_interventions"] < 1


def start_q() -> np.ndarray:
    """Both arms apart, at rest. Shape: (1, 2, 7)."""
    q = np.tile(np.array([0.3, 0.2, 0.0, 0.8, 0.0, 0.3, 0.0]), (1, 2, 1))
    q[0, 1, 0] = -0.3
    return q


def test_a_step_that_would_brake_into_a_static_obstacle_is_slowed() -> None:
    """A sphere where arm 0's hand would end after a full step and its braking, clear of it now: the full step is
    not taken, and the step taken brakes clear of the sphere."""
    config = EnvConfig(dynamics="torque", observe_joint_motion=True, obstacles={"static_kinds": ["sphere"]})
    f = BrakingFilter(config)
    q, actions = start_q(), np.ones((1, 2, 7))
    q_t = torch.as_tensor(q)
    target = f.targets(q_t, torch.as_tensor(actions))
    after = f._drives.step(q_t, torch.zeros_like(q_t), target)[0]  # where the full step ends (~68 mm on)
    hand = forward_kinematics(after[0, 0].numpy(), config.resolved_base_poses()[0])[7, :3, 3]
    sphere = ObstacleBatch(("sphere",), torch.as_tensor(hand)[None, None], torch.as_tensor(hand)[None, None],
                           torch.tensor([[0.005]], dtype=torch.float64))
    measure = f._obstacle_floor(sphere, q_t, 1, 1.0)[0]
    assert measure(q_t[None], torch.arange(1))[0, 0, 0] > config.collision_threshold + f.margin  # clear now
    out, intervened = f(q, np.zeros_like(q), actions, np.array([True]), sphere)
    assert intervened[0] and np.abs(out[0, 0]).max() < 1.0
    q_k, qd_k, _ = f._drives.step(q_t, torch.zeros_like(q_t), f.targets(q_t, torch.as_tensor(out)))
    hold = q_k
    for _ in range(f.braking_steps):  # the taken step and its braking stay clear of the sphere
        assert measure(q_k[None], torch.arange(1))[0].min() >= config.collision_threshold
        q_k, qd_k, _ = f._drives.step(q_k, qd_k, hold)
    free, _ = BrakingFilter(TORQUE)(q, np.zeros_like(q), actions, np.array([True]))
    np.testing.assert_array_equal(free, actions)  # without the sphere the full step is safe
    with pytest.raises(ValueError, match=r"static slots \['sphere'\] for each of the 1 rows.*got None"):
        f(q, np.zeros_like(q), actions, np.array([True]))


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
               obstacles={"static_kinds": [], "moving_kinds": ["sphere"], "moving_motions": ["pass"]}),
     "covers static obstacles only, got moving ones \\['sphere'\\]"),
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
