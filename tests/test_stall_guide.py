"""marl_arms.stall_guide: which arms are stalled, the tracker's step for them, through the filter."""

from __future__ import annotations

import pytest
import torch

from marl_arms.batched_env import BatchedDualArmEnv
from marl_arms.kinematics import JOINT_LOWER, JOINT_UPPER
from marl_arms.stall_guide import check_stall_guide, guide_actions, stalled_arms, tracker_actions
from marl_arms.tracker import limit_aware_step

NUM_ENVS = 8


def filtered_env(**config) -> BatchedDualArmEnv:
    env = BatchedDualArmEnv(config or None, NUM_ENVS, dtype=torch.float64, seed=5, safety_filter_margin=0.003,
                            compile=False)
    env.reset(seed=5)
    return env


def test_an_arm_is_stalled_only_far_from_its_target_without_progress_and_away_from_the_other_arm():
    error = torch.tensor([[0.05, 0.05], [0.005, 0.05], [0.05, 0.05]])
    next_error = error + 0.002  # moving away
    next_error[0, 1] = 0.04  # env 0: arm 1 comes 10 mm closer
    next_error[1, 1] = 0.0495  # env 1: arm 1 only 0.5 mm
    clearance = torch.tensor([0.2, 0.2, 0.05])  # env 2: within the band
    stalled = stalled_arms(error, next_error, clearance, stall_error=0.02, stall_progress=0.001, stall_clearance=0.07)
    assert stalled.tolist() == [[True, False], [False, True], [False, False]]


def test_the_guides_joint_step_makes_the_hand_step_and_stops_a_joint_at_its_limit():
    """The exact-saturation step of :func:`marl_arms.tracker.limit_aware_step`: away from the limits it makes the
    asked hand step (to DLS accuracy); with a joint at its upper limit and the step pushing past it, that joint stays
    and the others make up the step."""
    env = filtered_env()
    q = env.q.clone()
    jac = env.fk.jacobian(q)[..., :3, :]
    hand_step = 0.01 * torch.nn.functional.normalize(env.target_pos[:, 0] - env.ee_pos, dim=-1)  # 1 cm at the target
    dq = limit_aware_step(jac, hand_step, q, 0.01, 1.0, exact_saturation=True)
    torch.testing.assert_close((jac @ dq[..., None])[..., 0], hand_step, atol=5e-4, rtol=0.0)  # 5 % of the step
    joint = int(dq[0, 0].abs().argmax())  # the joint arm 0 of env 0 moves most, pinned at the limit it moves to
    pinned = q.clone()
    pinned[0, 0, joint] = float((JOINT_UPPER if dq[0, 0, joint] > 0 else JOINT_LOWER)[joint])
    jac = env.fk.jacobian(pinned)[..., :3, :]
    stopped = limit_aware_step(jac, hand_step, pinned, 0.01, 1.0, exact_saturation=True)
    assert abs(float(stopped[0, 0, joint])) < 1e-12
    made = (jac[0, 0] @ stopped[0, 0]).norm() / 0.01
    assert made > 0.9  # the other joints make up (nearly all of) the step


def test_tracker_actions_are_the_guides_step_in_action_units():
    env = filtered_env()
    q, scale = env.q.double(), env.config.max_joint_speed * env.config.dt
    dq = limit_aware_step(env.fk.jacobian(env.q)[..., :3, :], 0.5 * (env.target_pos[:, 0] - env.ee_pos), q, 0.01,
                          1.0, exact_saturation=True) / scale
    expected = dq / dq.abs().amax(-1, keepdim=True).clamp_min(1.0)
    torch.testing.assert_close(tracker_actions(env), expected)
    assert tracker_actions(env).abs().amax() == 1.0  # the far arms ask for full speed, scaled as a whole
    ids = torch.tensor([6, 1, 3])
    torch.testing.assert_close(tracker_actions(env, ids), expected[ids])  # on some envs: those rows


def test_a_stalled_arm_gets_the_trackers_step_and_a_moving_one_keeps_its_action():
    env = filtered_env()
    error = (env.target_pos[:, 0] - env.ee_pos).norm(dim=-1)
    actions = torch.zeros(NUM_ENVS, 2, 7, dtype=torch.float64)
    actions[:, 1] = tracker_actions(env)[:, 1]  # arm 1 heads for its target; arm 0 stands still ...
    actions[[0, 2], 0] = tracker_actions(env)[[0, 2], 0]  # ... but in envs 0 and 2, where it heads for its target
    targets, guided = guide_actions(env, actions, 0.02, 0.001, 0.0)
    assert guided[:, 1].logical_not().all()
    expect_stalled = (error[:, 0] > 0.02) & (env.clearance > 0.0)
    expect_stalled[[0, 2]] = False
    assert expect_stalled.any() and not expect_stalled.all() and torch.equal(guided[:, 0], expect_stalled)
    torch.testing.assert_close(targets[:, 1], actions[:, 1])
    torch.testing.assert_close(targets[~guided], actions[~guided])
    mixed = torch.where(guided[..., None], tracker_actions(env), actions)
    safe, _ = env.shield_actions(mixed)
    torch.testing.assert_close(targets[guided], safe[guided])
    before = error[guided[:, 0], 0]
    env.step(targets)  # stepped, the guided arms come closer to their targets
    after = (env.target_pos[:, 0] - env.ee_pos).norm(dim=-1)[guided[:, 0], 0]
    assert (after < before).all()


def test_no_stalled_arm_leaves_the_actions_alone():
    env = filtered_env()
    actions = torch.zeros(NUM_ENVS, 2, 7, dtype=torch.float64)
    targets, guided = guide_actions(env, actions, 1.0, 0.001, 0.0)  # no arm is a metre off
    assert not guided.any() and torch.equal(targets, actions)


@pytest.mark.parametrize("error, speed, clearance, match", [
    (0.0, 0.001, 0.07, "stall_error"), (1.5, 0.001, 0.07, "stall_error"), (True, 0.001, 0.07, "stall_error"),
    (0.02, 0.0, 0.07, "stall_progress"), (0.02, 0.06, 0.07, "stall_progress"),
    (0.02, float("nan"), 0.07, "stall_progress"), (0.02, 0.001, -0.01, "stall_clearance"),
])
def test_bad_settings_are_clear_errors(error, speed, clearance, match: str):
    with pytest.raises(ValueError, match=match):
        check_stall_guide(error, speed, clearance)


@pytest.mark.parametrize("config, match", [({"task": "track"}, "static-target task"),
                                           ({"action_mode": "task"}, "action_mode 'delta'")])
def test_only_static_targets_and_delta_actions_can_be_guided(config: dict, match: str):
    env = filtered_env(**config)
    actions = torch.zeros(NUM_ENVS, 2, 7, dtype=torch.float64)
    with pytest.raises(ValueError, match=match):
        guide_actions(env, actions, 0.02, 0.001, 0.07)


def test_guidance_needs_the_filter_in_the_loop():
    env = BatchedDualArmEnv(None, NUM_ENVS, dtype=torch.float64, seed=5, compile=False)
    with pytest.raises(ValueError, match="safety filter in the loop"):
        guide_actions(env, torch.zeros(NUM_ENVS, 2, 7, dtype=torch.float64), 0.02, 0.001, 0.07)
