"""Reward terms on hand-built states (numpy and torch give the same)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from marl_arms.envs import rewards as R
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER


def hand_built(to_torch: bool = False) -> R.StepQuantities:
    """Arm 0 is 1 cm off its target and moved joint 0 by +0.1 and joint 3 by -0.2; arm 1 sits on its target.

    The arms are 1 cm apart (below D = 2 cm), 4 cm closer than before the step; arm 1's own links are 5 cm apart.
    """
    dq = np.zeros((2, 7))
    dq[0, 0], dq[0, 3] = 0.1, -0.2
    values = dict(pos_error=np.array([0.01, 0.0]), dq=dq, clearance=np.array([0.01, 0.01]),
                  prev_clearance=np.array([0.05, 0.05]), self_distance=np.array([0.3, 0.05]))
    if to_torch:
        values = {k: torch.tensor(v) for k, v in values.items()}
    return R.StepQuantities(threshold=0.02, **values)


@pytest.mark.parametrize("to_torch", [False, True])
def test_terms_on_hand_built_state(to_torch):
    s = hand_built(to_torch)
    as_list = lambda x: np.asarray(x).tolist()  # noqa: E731
    assert as_list(R.position_error_l2(s)) == [0.01, 0.0]
    np.testing.assert_allclose(as_list(R.position_error_tanh(s, std=0.01)), [1 - math.tanh(1.0), 1.0])
    np.testing.assert_allclose(as_list(R.motion_l1(s)), [0.3, 0.0])
    assert as_list(R.collision(s)) == [1.0, 1.0]  # shared: both agents pay
    np.testing.assert_allclose(as_list(R.clearance_hinge(s, margin=0.05)), [0.06, 0.06])
    # h went from 3 cm to -1 cm; with rate 0.5 it may only shrink to 1.5 cm: violation 2.5 cm, shared
    np.testing.assert_allclose(as_list(R.clearance_barrier(s, rate=0.5)), [0.025, 0.025])
    assert as_list(R.self_collision(s)) == [0.0, 0.0]


@pytest.mark.parametrize("to_torch", [False, True])
def test_joint_pos_limits_counts_how_far_inside_the_margin(to_torch):
    """Arm 0: joint 0 0.05 rad above its lower limit, joint 6 0.02 below its upper one; arm 1 mid-range."""
    q = np.tile(0.5 * (JOINT_LOWER + JOINT_UPPER), (2, 1))
    q[0, 0], q[0, 6] = JOINT_LOWER[0] + 0.05, JOINT_UPPER[6] - 0.02
    s = hand_built(to_torch)
    s.q = torch.tensor(q) if to_torch else q
    np.testing.assert_allclose(np.asarray(R.joint_pos_limits(s, margin=0.1)), [0.05 + 0.08, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.asarray(R.joint_pos_limits(s, margin=0.01)), [0.0, 0.0], atol=1e-12)
    s.q = None
    with pytest.raises(ValueError, match="joint_pos_limits needs the joint angles"):
        R.joint_pos_limits(s, margin=0.1)


def test_hinge_is_zero_beyond_margin_and_collision_off_when_clear():
    s = hand_built()
    s.clearance = np.array([0.2, 0.2])
    assert R.clearance_hinge(s, margin=0.05).tolist() == [0.0, 0.0]
    assert R.collision(s).tolist() == [0.0, 0.0]


def test_barrier_allows_slow_approach_resting_and_moving_apart():
    s = hand_built()
    s.prev_clearance, s.clearance = np.array([0.12, 0.12]), np.array([0.10, 0.10])  # h: 10 cm -> 8 cm
    assert R.clearance_barrier(s, rate=0.3).tolist() == [0.0, 0.0]  # 20 % of h: within the allowed 30 %
    np.testing.assert_allclose(R.clearance_barrier(s, rate=0.1), [0.01, 0.01])  # 10 % allowed: 1 cm too fast
    s.prev_clearance = s.clearance.copy()  # resting close to the other arm (a target may lie there)
    assert R.clearance_barrier(s, rate=0.3).tolist() == [0.0, 0.0]
    s.prev_clearance = s.clearance - 0.01  # moving apart
    assert R.clearance_barrier(s, rate=0.3).tolist() == [0.0, 0.0]


def test_weighted_sum_and_names():
    terms = R.RewardTerms({"position_error_l2": {"weight": -2.0}, "collision": {"weight": -10.0},
                           "fine": {"term": "position_error_tanh", "weight": 0.5, "std": 0.01}})
    total, values = terms(hand_built())
    assert terms.names == ["position_error_l2", "collision", "fine"]
    expected = -2.0 * np.array([0.01, 0.0]) - 10.0 + 0.5 * np.array([1 - math.tanh(1.0), 1.0])
    np.testing.assert_allclose(total, expected)
    np.testing.assert_allclose(sum(values), total)


def test_empty_terms_give_zero_reward():
    total, values = R.RewardTerms({})(hand_built())
    assert total.tolist() == [0.0, 0.0] and values == []



@pytest.mark.parametrize("to_torch", [False, True])
def test_dynamics_terms_price_the_steps_torques(to_torch):
    """Arm 0 turns joint 0 at 2 rad/s against 3 N m and joint 3 at -4 rad/s with 1 N m (braking): 10 W; arm 1 rests
    holding 2 N m on joint 1."""
    s = hand_built(to_torch)
    torque, velocity = np.zeros((2, 7)), np.asarray(s.dq, dtype=float) / 0.05
    torque[0, 0], torque[0, 3], torque[1, 1] = 3.0, 1.0, 2.0
    s.torque, s.joint_velocity = (torch.tensor(torque), torch.tensor(velocity)) if to_torch else (torque, velocity)
    as_list = lambda x: np.asarray(x).tolist()  # noqa: E731
    np.testing.assert_allclose(as_list(R.mechanical_energy(s)), [(6.0 + 4.0) * 0.05, 0.0])
    np.testing.assert_allclose(as_list(R.effort(s)), [10.0 * 0.05, 4.0 * 0.05])
    assert as_list(R.in_motion(s, rest_speed=0.01)) == [1.0, 0.0]
    assert as_list(R.in_motion(s, rest_speed=2.5)) == [1.0, 0.0]  # joint 3 at 4 rad/s
    assert as_list(R.in_motion(s, rest_speed=5.0)) == [0.0, 0.0]


@pytest.mark.parametrize("term", ["mechanical_energy", "effort"])
def test_dynamics_terms_without_torques_name_what_is_missing(term):
    with pytest.raises(ValueError, match=f"reward term {term} needs the step's joint torques"):
        R.TERMS[term](hand_built())


def test_only_torque_terms_ask_for_inverse_dynamics():
    assert not R.RewardTerms({"motion_l1": {"weight": -1.0}, "in_motion": {"weight": -1.0, "rest_speed": 0.01}}
                             ).needs_torques
    assert R.RewardTerms({"energy": {"term": "mechanical_energy", "weight": -0.1}}).needs_torques
