"""The safety filter's core choice: candidate order, the required distance, and the in-the-loop (training) filter."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.envs.parallel_env import DualArmParallelEnv
from marl_arms.envs.simulator import Episode
from marl_arms.safety.filter import SafetyFilter
from marl_arms.safety.safe_motion import required_distance, safe_step, speed_margin, speed_pairs


def test_speed_margin_grows_from_the_margin_at_rest_to_the_fast_one_at_full_speed() -> None:
    actions = torch.zeros(3, 2, 7)
    actions[1, 0, 3], actions[2, 1, 6] = -0.5, 1.0  # half speed on one joint; full speed on one joint of arm 1
    torch.testing.assert_close(speed_margin(actions, 0.01, 0.03), torch.tensor([0.01, 0.02, 0.03]))


def test_required_distance_takes_one_margin_per_row() -> None:
    current = torch.tensor([[0.03, 0.05], [0.03, 0.05]])  # (E, 2): self distances of two rows
    margins = torch.tensor([0.0, 0.02])
    per_row = required_distance(current, 0.02, margins)
    for row, m in enumerate(margins.tolist()):
        torch.testing.assert_close(per_row[row], required_distance(current[row], 0.02, m))
    assert per_row[0].tolist() != per_row[1].tolist()


def test_speed_pairs_try_the_most_motion_first_then_back_off() -> None:
    pairs = speed_pairs((0.0, 1.0, 0.5))
    assert pairs[0].tolist() == [1.0, 1.0] and pairs[-1].tolist() == [0.0, 0.0]
    assert (pairs.sum(1)[:-1] >= pairs.sum(1)[1:]).all() and len(pairs) == 9
    pairs = speed_pairs((1.0, 0.0, -0.5)).tolist()
    assert pairs == [[1.0, 1.0], [1.0, 0.0], [0.0, 1.0], [1.0, -0.5], [-0.5, 1.0], [0.0, -0.5], [-0.5, 0.0],
                     [0.0, 0.0]]  # forward first, then one arm yields; never both backing off


def test_required_distance_is_margin_or_no_closer() -> None:
    current = torch.tensor([0.5, 0.022, 0.01])
    np.testing.assert_allclose(required_distance(current, 0.02, 0.003), [0.023, 0.022, 0.02001], atol=1e-9)


LIMITS = (torch.full((7,), -3.0), torch.full((7,), 3.0))


def test_safe_step_slows_only_the_rows_that_need_it() -> None:
    # a toy "distance": clearance = 1 - |q| of arm 0's first joint, self distance far; threshold 0.5, no margin
    distances = lambda q: (1.0 - q[:, 0, 0].abs(), torch.ones(len(q), 2))  # noqa: E731
    q = torch.zeros(2, 2, 7, dtype=torch.float64)
    step = torch.zeros_like(q)
    step[:, 0, 0] = torch.tensor([0.2, 0.8])  # row 0 stays at 0.8 clearance; row 1 would drop to 0.2
    step[:, 1, 0] = 0.1  # arm 1 moves freely
    q_next, alpha, changed = safe_step(q, step, distances(q), distances, speed_pairs(), LIMITS, 0.5, 0.0)
    assert alpha[0].tolist() == [1.0, 1.0] and torch.equal(q_next[0], step[0])
    assert changed.tolist() == [False, True]
    # the slide keeps arm 0 just clear of the limit (0.5 + the 0.5 mm buffer) and leaves arm 1 alone
    assert q_next[1, 0, 0] == pytest.approx(0.4995) and q_next[1, 1, 0] == 0.1
    assert alpha[1].tolist() == pytest.approx([0.4995 / 0.8, 1.0])


def test_safe_step_slides_along_the_limit() -> None:
    # clearance = 0.6 - q[arm 0, joint 0] - q[arm 0, joint 1]; at D = 0.5 + 0.1 now; the step closes in along joint 0
    distances = lambda q: (0.6 - q[:, 0, 0] - q[:, 0, 1], torch.ones(len(q), 2))  # noqa: E731
    q = torch.zeros(1, 2, 7, dtype=torch.float64)
    step = torch.zeros_like(q)
    step[0, 0, :2] = torch.tensor([0.3, -0.1])  # clearance 0.4 as asked
    q_next, alpha, changed = safe_step(q, step, distances(q), distances, speed_pairs(), LIMITS, 0.5, 0.0)
    assert distances(q_next)[0] == pytest.approx(0.5005)  # down to the limit (+ the buffer), not further
    # the projection onto g·u >= -0.0995 with g = (-1, -1): g·s = -0.2, so u = s + (0.1005 / 2) g
    np.testing.assert_allclose(q_next[0, 0, :2].numpy(), [0.24975, -0.15025], atol=1e-9)
    assert alpha[0].tolist() == pytest.approx([0.8995, 1.0])  # the share of the asked motion kept


def test_a_slide_that_keeps_all_the_asked_motion_still_counts_as_a_change() -> None:
    # clearance = 0.5 + q[arm 0, joint 1], at D now; the step moves joint 0 only, so it keeps the arms at D (too close)
    distances = lambda q: (0.5 + q[:, 0, 1], torch.ones(len(q), 2))  # noqa: E731
    q, step = torch.zeros(1, 2, 7, dtype=torch.float64), torch.zeros(1, 2, 7, dtype=torch.float64)
    step[0, 0, 0] = 0.1
    q_next, alpha, changed = safe_step(q, step, distances(q), distances, speed_pairs(), LIMITS, 0.5, 0.01)
    assert alpha[0].tolist() == [1.0, 1.0]  # all of the asked motion is kept...
    assert changed[0] and q_next[0, 0, 1] > 0.0  # ...and the slide adds a move away, which must not be dropped


def test_safe_step_backs_one_arm_off_within_the_joint_limits() -> None:
    # clearance = 0.6 - q[arm 0, joint 0] + q[arm 1, joint 1]; at D = 0.5 now, and both arms' steps close in head-on,
    # so the slide would all but stop them and the back-off goes first
    distances = lambda q: (0.6 - q[:, 0, 0] + q[:, 1, 1], torch.ones(len(q), 2))  # noqa: E731
    q = torch.zeros(1, 2, 7, dtype=torch.float64)
    q[0, 1, 1] = -0.1
    step = torch.zeros_like(q)
    step[0, 0, 0], step[0, 1, 1] = 0.2, -0.2
    pairs, upper = speed_pairs((1.0, 0.0, -1.0)), torch.full((7,), 3.0)
    q_next, alpha, _ = safe_step(q, step, distances(q), distances, pairs, (torch.full((7,), -3.0), upper), 0.5, 0.0)
    assert alpha[0].tolist() == [1.0, -1.0]  # arm 0 goes on while arm 1 backs off its whole step
    assert q_next[0, 0, 0] == pytest.approx(0.2) and q_next[0, 1, 1] == pytest.approx(0.1)
    upper = torch.tensor([3, 0.05, 3, 3, 3, 3, 3]).to(q)  # arm 1's back-off now stops at 0.05: clearance 0.45...
    q_next, alpha, _ = safe_step(q, step, distances(q), distances, pairs, (torch.full((7,), -3.0), upper), 0.5, 0.0)
    assert alpha[0].tolist() == [-1.0, 1.0]  # ...so the candidate was checked as clipped, and arm 0 yields instead
    assert q_next[0, 0, 0] == pytest.approx(-0.2) and q_next[0, 1, 1] == pytest.approx(-0.3)


def _bang_bang(steps: int, seed: int) -> np.ndarray:
    return np.sign(np.random.default_rng(seed).normal(size=(steps, 2, 7)))


@pytest.mark.parametrize("action_mode", ["delta", "absolute"])
def test_training_filter_makes_the_evaluation_filters_choice(action_mode: str) -> None:
    """The batched env's in-the-loop filter steps exactly as the coal ParallelEnv behind :class:`SafetyFilter`."""
    config = EnvConfig(max_steps=25, action_mode=action_mode)
    starts = BatchedDualArmEnv(config, 6, dtype=torch.float64, seed=3, close_start_share=1.0,
                               close_start_clearance=0.05)
    episodes = [Episode(q0, np.repeat(q0[None], config.max_steps + 1, 0)) for q0 in starts.q.numpy()]
    batched = BatchedDualArmEnv(config, 1, dtype=torch.float64, safety_filter_margin=0.003, safety_filter_weight=-1.0)
    reference, shield = DualArmParallelEnv(config), SafetyFilter(config, margin=0.003)
    slowed = 0
    for k, episode in enumerate(episodes):
        batched.reset_to([episode])
        reference.reset(options={"episode": episode})
        for a in _bang_bang(config.max_steps - 1, k):
            out, intervened = shield(reference.sim.q[None], a[None])
            reference.step({"arm_0": out[0, 0], "arm_1": out[0, 1]})
            step = batched.step(torch.as_tensor(a[None]))
            slowdown = step.info["safety_filter_slowdown"]
            assert bool((slowdown > 0).any()) == bool(intervened[0])
            np.testing.assert_allclose(batched.q[0].numpy(), reference.sim.q, atol=1e-9)
            assert reference.sim.clearance >= config.collision_threshold  # coal, the referee
            np.testing.assert_allclose(step.info["reward_terms"]["safety_filter"].numpy(),
                                       -slowdown.mean(1, keepdim=True).expand(-1, 2).numpy())
            slowed += int(intervened[0])
    assert slowed >= 5  # the test has teeth: the reckless actions were stopped


def test_training_filter_off_by_default_leaves_the_step_alone() -> None:
    env = BatchedDualArmEnv(None, 4, seed=0)
    step = env.step(torch.zeros(4, 2, 7))
    assert "safety_filter_slowdown" not in step.info and "safety_filter" not in step.info["reward_terms"]


@pytest.mark.parametrize("kwargs, message", [
    ({"safety_filter_margin": 0.5}, r"margin must be a number in \[0, 0.1\] m, got 0.5"),
    ({"safety_filter_weight": -1.0}, "safety_filter_weight=-1.0 needs the filter in the loop"),
    ({"safety_filter_margin": 0.003, "safety_filter_weight": float("nan")}, "safety_filter_weight must be a finite"),
])
def test_bad_training_filter_arguments(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        BatchedDualArmEnv(None, 2, **kwargs)
