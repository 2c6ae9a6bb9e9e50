"""``analysis/collision_report.py``: the per-episode collision lines and the summary; ``--failures``."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import yaml

from analysis import collision_report
from marl_arms.config import EnvConfig
from marl_arms.control.ik import position_jacobian
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, forward_kinematics
from tests.trainers.test_cli import make_run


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
    traces = collision_report.clearance_traces(still, config, 10, seed=0)
    clearance, errors, final_q, final_error = traces.clearance, traces.errors, traces.final_q, traces.final_error
    assert clearance.shape == (10, 16) and np.allclose(clearance, clearance[:, :1])  # nothing moves
    assert final_q.shape == (10, 2, 7) and final_error.shape == (10, 2, 3)
    assert traces.self_distance.shape == (10, 16, 2) and np.allclose(traces.q, traces.q[:, :1])
    assert (traces.self_distance > config.collision_threshold).all()  # starts are drawn collision-free
    np.testing.assert_allclose(np.linalg.norm(final_error, axis=-1), errors[:, -1])
    rng = np.random.default_rng(0)
    reckless = lambda obs, state: np.sign(rng.normal(size=(len(obs), 2, 7)))  # noqa: E731
    traces = collision_report.clearance_traces(reckless, config, 40, seed=0)
    assert (traces.clearance < config.collision_threshold).any() and traces.errors.shape == (40, 16, 2)


def test_batched_traces_are_the_coal_traces_of_the_same_episodes() -> None:
    config = EnvConfig(max_steps=25)

    def towards_the_other_arm(obs: np.ndarray, state: np.ndarray) -> np.ndarray:  # per row: brings the arms together
        q = state[:, :14].reshape(-1, 2, 7)
        return np.clip(3.0 * (q[:, ::-1] - q), -1.0, 1.0)

    coal = collision_report.clearance_traces(towards_the_other_arm, config, 20, seed=40)
    batched = collision_report.batched_traces(towards_the_other_arm, config, 20, seed=40, batch_size=8)
    assert (coal.clearance < config.collision_threshold).any()
    for name, a, b in zip(coal._fields, coal, batched):
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-12, err_msg=name)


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
    text = collision_report.failure_report(errors, collided, success_threshold=0.01, seed=50).splitlines()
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
    traces = collision_report.clearance_traces(still, config, 6, seed=0)
    clearance, errors = traces.clearance, traces.errors
    collided = (clearance < config.collision_threshold).any(1)
    assert errors.shape == (6, 11, 2) and not collided.any() and np.allclose(errors, errors[:, :1])
    summary = collision_report.failure_report(errors, collided, 0.01, seed=0).splitlines()[-1]
    failed = int(summary.split()[0])
    assert failed > 0 and summary.endswith(f"{failed} lagging arms stalled over the last 30 % of the episode")


def test_causes_tell_a_deadlock_from_a_joint_limit_in_the_way() -> None:
    clearance = np.full((4, 11), 0.2)
    clearance[0, 6:] = 0.035  # pressed together at D + 15 mm over the last 30 %: blocked
    clearance[1, 8:] = 0.035  # only the last 3 of 4 late steps close: still blocked by the median
    final_q = np.tile(0.5 * (JOINT_LOWER + JOINT_UPPER), (4, 2, 1))
    final_q[2:, 1, 3] = JOINT_UPPER[3] - 0.005  # the lagging arm 1 ends at a limit in episodes 2 and 3
    final_q[1, 0, 0] = JOINT_LOWER[0]  # a limit of the arm that is not lagging does not count
    base_poses = EnvConfig().resolved_base_poses()
    frames = forward_kinematics(torch.as_tensor(final_q[2, 1]), torch.as_tensor(base_poses[1]))
    column = position_jacobian(frames).numpy()[:, 3]  # where joint 4 moves arm 1's hand (world)
    final_error = np.zeros((4, 2, 3))
    final_error[2, 1] = 0.05 * column / np.linalg.norm(column)  # the target lies past the limit: in the way
    final_error[3, 1] = -final_error[2, 1]  # the target lies back from it: the joint only rests there
    lagging = np.array([0, 1, 1, 1])
    got = collision_report.causes(clearance, final_q, lagging, 0.02, final_error, base_poses)
    assert got == ["blocked", "blocked", "limit", ""]
    clearance[1, 8:] = 0.06
    assert collision_report.causes(clearance, final_q, lagging, 0.02, final_error, base_poses)[1] == ""
    reached_q = final_q[2:].copy()
    reached_q[0, 0, 0] = JOINT_LOWER[0]  # one of the arms that reach its target rests on a limit
    reached_error = final_error[2:].copy()
    reached_error[:, 0] = 0.001  # arm 0 of both episodes is 1.7 mm off, arm 1 50 mm
    rate = collision_report.limit_base_rate(reached_q, reached_error, base_poses, 0.01)
    assert rate.startswith("of the 2 arms within 10 mm of their target at the end, 1 end with a joint at a limit")
    errors = np.full((3, 11, 2), 0.05)
    summary = collision_report.failure_report(errors, np.zeros(3, bool), 0.01, 0, ["blocked", "", "limit"])
    assert summary.splitlines()[-1] == "causes: 1 blocked by the other arm, 1 at a joint limit, 1 neither"


def test_late_clearance_tells_where_failed_and_successful_episodes_rest() -> None:
    clearance = np.full((4, 11), 0.2)
    clearance[0, 7:] = 0.05  # failed, resting 30 mm above D: inside a 50 mm hinge band
    clearance[1, 7:] = 0.09  # failed, outside it
    failed = np.array([True, True, False, False])
    line = collision_report.late_clearance(clearance, failed, threshold=0.02, band=0.05)
    assert "failed 54 / 70 / 86 mm (2 episodes, 1 within the hinge band)" in line
    assert "succeeded 200 / 200 / 200 mm (2 episodes, 0 within the hinge band)" in line
    assert line.endswith("below D + 50 mm = 70 mm")
    plain = collision_report.late_clearance(clearance, np.zeros(4, bool), threshold=0.02, band=None)
    assert "failed" not in plain and "hinge" not in plain


def test_failure_sides_counts_the_lagging_arm_whose_target_is_across() -> None:
    errors = np.zeros((4, 3, 2))
    errors[0, -1] = [0.05, 0.0]   # arm_0 lags, its target across
    errors[1, -1] = [0.0, 0.04]   # arm_1 lags, its target on its own side
    errors[2, -1] = [0.03, 0.0]   # arm_0 lags, own side
    failed = np.array([True, True, True, False])
    past = np.array([[0.1, -0.2], [-0.1, -0.3], [-0.05, 0.02], [0.2, 0.1]])
    line = collision_report.failure_sides(errors, failed, past)
    assert "arm_0 1 of its 2 failures (all episodes: 50.0 %)" in line
    assert "arm_1 0 of its 1 failures (all episodes: 50.0 %)" in line



def test_failures_are_binned_by_how_tight_the_targets_are() -> None:
    d = 0.02
    target_clearance = d + np.array([0.001, 0.002, 0.015, 0.08, 0.2])
    failed = np.array([True, False, True, False, True])
    line = collision_report.failure_by_target_clearance(failed, target_clearance, d)
    assert "0-3 mm: 1 of 2 (50 %)" in line and "10-20 mm: 1 of 1 (100 %)" in line
    assert "3-10 mm: 0 of 0," in line and ">= 60 mm: 2 of 2 (100 %)" not in line and ">= 60 mm: 1 of 2 (50 %)" in line


@pytest.mark.parametrize("task", ["reach", "track"])
def test_failures_of_a_run_say_where_the_targets_lie_on_static_tasks(task, tmp_path, capsys) -> None:
    run = make_run(tmp_path / "run")
    config = yaml.safe_load((run / "config.yaml").read_text())
    config["env"]["task"] = task
    config["close_start_share"] = 0.3 if task == "reach" else 0.0
    (run / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    assert collision_report.main([str(run), "--episodes", "3", "--failures"]) == 0
    out = capsys.readouterr().out
    assert "episodes failed" in out and "clearance over the last 30 %" in out
    assert ("failed episodes by target clearance" in out) == (task == "reach")
    assert ("lagging arm's target past the mid-plane" in out) == (task == "reach")


def hand_built_traces(self_distance: np.ndarray) -> collision_report.Traces:
    """Traces of E episodes whose only content is ``self_distance`` (m; (E, T + 1, 2)) and a bent elbow."""
    episodes, steps = self_distance.shape[:2]
    q = np.zeros((episodes, steps, 2, 7))
    q[..., 3] = np.deg2rad(80.0)
    q[..., 5] = JOINT_UPPER[5]  # joint 6 at its upper limit
    errors = np.full((episodes, steps, 2), 0.004)
    return collision_report.Traces(np.full((episodes, steps), 0.2), errors, q, np.zeros((episodes, 2, 3)),
                                   self_distance, np.zeros((episodes, 2, 7)))


def test_self_report_lists_each_touching_arm_with_its_steps_and_joints() -> None:
    s = np.full((4, 11, 2), 0.2)
    s[1, 7:10, 1] = 0.015  # seed 21, arm 1: steps 7-9 below D
    s[2, 0:2, 0] = 0.019  # seed 22, arm 0: the start and step 1
    s[3, :, 0] = 0.025  # seed 23: near (within 10 mm of D), never below
    target_self = np.full((4, 2), 0.1)
    target_self[1, 1] = 0.021
    text = collision_report.self_report(hand_built_traces(s), threshold=0.02, seed=20,
                                        target_self=target_self).splitlines()
    assert len(text) == 1 + 2 + 3
    assert text[1].split() == ["21", "1", "7", "9", "3", "200.0", "15.0", "200.0", "21.0", "4.0", "80.0", "6+"]
    assert text[2].split()[:6] == ["22", "0", "0", "1", "2", "19.0"]
    assert text[3] == "2 self contacts in 4 episodes (arm_0 1, arm_1 1); 1 of them within the first 5 steps"
    assert text[4].startswith("arms whose self distance came within 10 mm of D: arm_0 2, arm_1 1 of 4")
    assert text[5].startswith("targets whose configuration is within 10 mm of D (self): arm_0 0, arm_1 1")


def test_target_self_distance_is_the_sims_self_distance_at_the_target() -> None:
    config = EnvConfig(max_steps=5)
    absolute = EnvConfig(max_steps=5, action_mode="absolute")
    still = lambda obs, state: np.zeros((len(obs), 2, 7))  # noqa: E731
    traces = collision_report.clearance_traces(still, config, 4, seed=3)
    got = collision_report.target_self_distance(config, traces.target_q)
    half, mid = 0.5 * (JOINT_UPPER - JOINT_LOWER), 0.5 * (JOINT_UPPER + JOINT_LOWER)
    to_target = lambda obs, state: (traces.target_q - mid) / half  # noqa: E731  (absolute mode: the target itself)
    reached = collision_report.clearance_traces(to_target, absolute, 4, seed=3)
    np.testing.assert_allclose(reached.q[:, -1], traces.target_q, atol=1e-9)
    np.testing.assert_allclose(got, reached.self_distance[:, -1], atol=1e-6)
    assert got.shape == (4, 2) and (got > config.collision_threshold).all()


def test_a_plain_report_of_a_run_has_the_self_contacts(tmp_path, capsys) -> None:
    run = make_run(tmp_path / "run")
    assert collision_report.main([str(run), "--episodes", "3"]) == 0
    out = capsys.readouterr().out
    assert "episodes collided" in out and "self contacts in 3 episodes" in out
    assert "targets whose configuration is within 10 mm of D (self)" in out
