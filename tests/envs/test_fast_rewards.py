"""The compiled reward kernel equals the reward terms of marl_arms.envs.rewards (the definition)."""

from __future__ import annotations

import numpy as np
import pytest

from marl_arms.config import default_rewards
from marl_arms.envs.fast_rewards import CompiledRewardTerms
from marl_arms.envs.rewards import RewardTerms, StepQuantities
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER

ALL_TERMS = {
    **default_rewards(),
    "coarse": {"term": "position_error_tanh", "weight": 0.3, "std": 0.2},
    "wide_hinge": {"term": "clearance_hinge", "weight": -3.0, "margin": 0.2},
    "slow_barrier": {"term": "clearance_barrier", "weight": -40.0, "rate": 0.1},
    "joint_pos_limits": {"weight": -2.0, "margin": 0.3},
    "obstacle_collision": {"weight": -10.0},
    "obstacle_clearance_hinge": {"weight": -20.0, "margin": 0.05},
}


@pytest.mark.parametrize("seed", range(5))
def test_kernel_equals_reward_terms(seed):
    rng = np.random.default_rng(seed)
    terms = RewardTerms(ALL_TERMS)
    compiled = CompiledRewardTerms(terms)
    for _ in range(200):
        pos_error = rng.uniform(0, 0.5, 2) * rng.choice([1e-3, 1.0])
        dq = rng.uniform(-0.1, 0.1, (2, 7))
        clearance = float(rng.uniform(-0.05, 0.2))
        prev = clearance + float(rng.uniform(-0.05, 0.05))
        self_d = rng.uniform(-0.02, 0.2, 2)
        q = rng.uniform(JOINT_LOWER - 0.05, JOINT_UPPER + 0.05, (2, 7))  # near and past the limits too
        obstacle = rng.uniform(-0.02, 0.1, 2)
        quantities = StepQuantities(pos_error, dq, np.full(2, clearance), np.full(2, prev), self_d, 0.02, q=q,
                                    obstacle_clearance=obstacle)
        expected_total, expected = terms(quantities)
        total, values = compiled(pos_error, dq, clearance, prev, self_d, 0.02, q=q, obstacle_clearance=obstacle)
        np.testing.assert_allclose(values, np.array(expected), rtol=0, atol=1e-14)
        np.testing.assert_allclose(total, expected_total, rtol=0, atol=1e-13)


def test_unknown_terms_fall_back_to_the_definition():
    assert CompiledRewardTerms.supports(RewardTerms(ALL_TERMS))
    from marl_arms.envs import rewards

    rewards.TERMS["custom_zero"] = lambda s: s.pos_error * 0.0
    try:
        custom = RewardTerms({"custom_zero": {"weight": 1.0}})
        assert not CompiledRewardTerms.supports(custom)
    finally:
        del rewards.TERMS["custom_zero"]
