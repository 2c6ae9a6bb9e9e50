"""PettingZoo acceptance tests, the env card's contract, determinism and bad input."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test

from marl_arms import env, parallel_env
from marl_arms.envs.parallel_env import reward_terms
from marl_arms.envs.tasks import mid_plane, past_mid_plane
from marl_arms.evaluation.effort import effort as effort_of
from marl_arms.evaluation.effort import mechanical_energy, peak_torque_share
from marl_arms.robot.dynamics import DualArmDynamics
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, end_effector_position

TASKS = ["reach", "cross", "track"]


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("action_mode", ["delta", "absolute", "task"])
def test_parallel_api(task, action_mode):
    parallel_api_test(parallel_env(task=task, action_mode=action_mode, max_steps=30), num_cycles=80)


@pytest.mark.parametrize("task", TASKS)
def test_parallel_seed(task):
    parallel_seed_test(lambda: parallel_env(task=task, max_steps=30), num_cycles=60)


def test_aec_api():
    api_test(env(max_steps=30), num_cycles=60)


def test_render():
    render_test(lambda render_mode=None: env(render_mode=render_mode, max_steps=3))


def test_rgb_array_shows_something():
    e = parallel_env(render_mode="rgb_array", max_steps=5)
    e.reset(seed=0)
    image = e.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    assert image.std() > 5  # not a blank canvas
    e.close()


def test_metadata_and_spaces():
    e = parallel_env()
    assert {"name", "render_modes", "render_fps"} <= set(e.metadata)
    assert e.possible_agents == ["arm_0", "arm_1"]
    assert e.observation_space("arm_0") is e.observation_space("arm_0")
    assert e.action_space("arm_1").shape == (7,)
    assert e.observation_space("arm_0").shape == (38,)
    assert e.state_space.shape == (37,)
    assert set(e.base_poses) == {"arm_0", "arm_1"} and e.base_poses["arm_0"].shape == (4, 4)


def test_infos_have_the_documented_keys(small_env):
    _, infos = small_env.reset(seed=0)
    obs, _, _, _, infos = small_env.step({a: np.zeros(7, np.float32) for a in small_env.agents})
    for agent in ("arm_0", "arm_1"):
        info = infos[agent]
        assert {"q", "ee_pos", "target_pos", "pos_error", "clearance", "collision", "joints_clipped",
                "reward/collision", "self_distance", "success"} <= set(info)
        assert np.isclose(info["pos_error"], np.linalg.norm(info["target_pos"] - info["ee_pos"]))
    assert infos["arm_0"]["clearance"] == infos["arm_1"]["clearance"]
    shared = infos["arm_0"]["reward/collision"], infos["arm_1"]["reward/collision"]
    assert shared[0] == shared[1]


def test_dynamics_infos_sum_to_the_evaluations_energy():
    """Per-step ``energy_j`` and ``effort`` in the infos add up to what the evaluation computes from the episode's
    joint trajectory afterwards (``DualArmDynamics.trajectory_torques``, the same scheme from the whole path)."""
    e = parallel_env(max_steps=15, dynamics_infos=True)
    _, infos = e.reset(seed=3)
    rng = np.random.default_rng(0)
    q, energy, effort, peak = [np.stack([infos[a]["q"] for a in e.possible_agents])], np.zeros(2), np.zeros(2), []
    while e.agents:
        _, _, _, _, infos = e.step({a: rng.uniform(-1, 1, 7).astype(np.float32) for a in e.agents})
        q.append(np.stack([infos[a]["q"] for a in e.possible_agents]))
        energy += [infos[a]["energy_j"] for a in e.possible_agents]
        effort += [infos[a]["effort"] for a in e.possible_agents]
        peak.append([infos[a]["peak_torque_share"] for a in e.possible_agents])
    qd, _, tau = DualArmDynamics(e.sim.base_poses).trajectory_torques(np.stack(q), e.config.dt)
    limits = e.sim.dynamics.config.array("torque_limits")
    np.testing.assert_allclose(energy, mechanical_energy(tau, qd, e.config.dt), rtol=1e-12)
    np.testing.assert_allclose(effort, effort_of(tau, e.config.dt), rtol=1e-12)
    np.testing.assert_allclose(np.max(peak, 0), peak_torque_share(tau, limits), rtol=1e-12)
    assert energy.min() > 0 and set(infos["arm_0"]) >= {"joint_torque", "energy_j", "effort", "peak_torque_share"}


def test_dynamics_infos_are_off_by_default(small_env):
    small_env.reset(seed=0)
    _, _, _, _, infos = small_env.step({a: np.zeros(7, np.float32) for a in small_env.agents})
    assert "energy_j" not in infos["arm_0"] and small_env.sim.dynamics is None


def test_observation_is_in_own_base_frame(small_env):
    small_env.reset(seed=3)
    obs, _, _, _, infos = small_env.step({a: np.full(7, 0.3, np.float32) for a in small_env.agents})
    poses = small_env.sim.base_poses
    to_base = lambda i, p: poses[i, :3, :3].T @ (p - poses[i, :3, 3])  # noqa: E731
    target = small_env.sim.current_target()
    for i, agent in enumerate(small_env.possible_agents):
        j = 1 - i
        o, q = obs[agent], infos[agent]["q"]
        np.testing.assert_array_equal(o[0:7], q)
        np.testing.assert_array_equal(o[7:14], infos[small_env.possible_agents[j]]["q"])
        np.testing.assert_allclose(o[14:17], to_base(i, target[i]), atol=1e-12)
        np.testing.assert_allclose(o[17:20], to_base(i, target[j]), atol=1e-12)
        np.testing.assert_allclose(o[20:23], end_effector_position(q), atol=1e-12)  # FK in the arm's own frame
        np.testing.assert_allclose(o[23:26], o[14:17] - o[20:23], atol=1e-12)
        np.testing.assert_allclose(o[26:29], to_base(i, infos[small_env.possible_agents[j]]["ee_pos"]), atol=1e-12)
        assert o[29] == infos[agent]["clearance"] and 0.0 < o[30] < 1.0
        towards_other = small_env.sim.separation * (1.0 if i == 0 else -1.0)
        np.testing.assert_allclose(o[31:34], poses[i, :3, :3].T @ towards_other, atol=1e-12)
        error = np.linalg.norm(o[23:26])
        np.testing.assert_allclose(o[34:37], o[23:26] / max(error, 0.01), atol=1e-12)
        d = small_env.config.collision_threshold
        assert o[37] == pytest.approx(min(max((infos[agent]["clearance"] - d) / 0.02, -1.0), 1.0), abs=1e-12)
    np.testing.assert_array_equal(small_env.state()[:7], obs["arm_0"][0:7])  # the state stays in the world frame
    np.testing.assert_allclose(small_env.state()[20:23], infos["arm_0"]["ee_pos"])


def test_reward_is_sum_of_reported_terms(small_env):
    """Each agent's own terms, the shared collision terms included."""
    small_env.reset(seed=1)
    _, rewards, _, _, infos = small_env.step({a: np.ones(7, np.float32) for a in small_env.agents})
    for agent in small_env.possible_agents:
        assert np.isclose(rewards[agent], sum(reward_terms(infos[agent]).values()))


def test_start_and_targets_are_collision_free():
    e = parallel_env(max_steps=10)
    d = e.config.collision_threshold
    for seed in range(20):
        _, infos = e.reset(seed=seed)
        assert infos["arm_0"]["clearance"] >= d
        assert all(infos[a]["self_distance"] >= d for a in e.agents)
        target_q = e.sim.episode.target_q
        for q in target_q[:: max(1, len(target_q) // 5)]:
            assert e.sim.configuration_is_free(q)


def test_cross_targets_lie_past_the_mid_plane_and_starts_on_the_own_side():
    e = parallel_env(task="cross", max_steps=10)
    plane = mid_plane(e.sim.base_poses)
    for seed in range(10):
        _, infos = e.reset(seed=seed)
        target = np.stack([infos[a]["target_pos"] for a in e.agents])
        start = np.stack([infos[a]["ee_pos"] for a in e.agents])
        assert (past_mid_plane(target, *plane) >= e.config.cross_margin).all()
        assert (past_mid_plane(start, *plane) <= -e.config.cross_margin).all()
        assert e.sim.configuration_is_free(e.sim.episode.target_q[0]) and infos["arm_0"]["clearance"] >= 0.02


def test_track_targets_move_and_state_holds_next_point():
    e = parallel_env(task="track", max_steps=40)
    obs, _ = e.reset(seed=0)
    np.testing.assert_allclose(e.state()[14:17], e.sim.target_pos[1][0])  # l_{t+1} at t = 0
    assert np.linalg.norm(e.sim.target_pos[-1] - e.sim.target_pos[0]) > 1e-3
    step_sizes = np.linalg.norm(np.diff(e.sim.target_pos, axis=0), axis=-1)
    assert step_sizes.max() < 0.05  # smooth: below 5 cm per step


@pytest.mark.parametrize("target, action_mode", [("position", "delta"), ("pose", "delta"), ("position", "absolute")])
def test_joint_motion_slots_hold_the_last_steps_joint_velocities(target, action_mode):
    e = parallel_env(task="reach", target=target, action_mode=action_mode, observe_joint_motion=True, max_steps=20)
    plain = parallel_env(task="reach", target=target, action_mode=action_mode, max_steps=20)
    obs, _ = e.reset(seed=3)
    plain_obs, _ = plain.reset(seed=3)
    start, size = 38 + (6 if target == "pose" else 0), 14
    assert obs["arm_0"].shape == e.observation_space("arm_0").shape == (start + size,)
    assert e.state().shape == e.state_space.shape == (37 + (start - 38) + size,)
    assert not obs["arm_0"][start:].any() and not e.state()[-size:].any()  # at rest after the reset
    rng = np.random.default_rng(0)
    for _ in range(20):
        q_before = e.sim.q.copy()
        actions = {a: rng.uniform(-1.5, 1.5, 7).astype(np.float32) for a in e.agents}  # some clip
        obs, *_ = e.step(actions)
        plain_obs, *_ = plain.step(actions)
        velocity = (e.sim.q - q_before) / e.config.dt  # (2, 7)
        np.testing.assert_allclose(e.state()[-size:], velocity.reshape(-1), atol=1e-9)
        for i, agent in enumerate(e.possible_agents):
            np.testing.assert_allclose(obs[agent][start:], np.concatenate([velocity[i], velocity[1 - i]]), atol=1e-9)
            np.testing.assert_array_equal(obs[agent][:start], plain_obs[agent])  # the other slots: the plain layout
            assert e.observation_space(agent).contains(obs[agent])
    assert np.abs(velocity).max() > 0.5 * (e.config.max_joint_speed if action_mode == "delta" else 1.0)


def test_joint_motion_env_passes_the_api_test():
    parallel_api_test(parallel_env(task="reach", observe_joint_motion=True, max_steps=30), num_cycles=40)


def test_truncation_at_max_steps(small_env):
    small_env.reset(seed=0)
    for t in range(small_env.config.max_steps):
        _, _, terms, truncs, _ = small_env.step({a: np.zeros(7, np.float32) for a in small_env.possible_agents})
        assert not any(terms.values())
        assert all(truncs.values()) == (t == small_env.config.max_steps - 1)
    assert small_env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        small_env.step({a: np.zeros(7, np.float32) for a in small_env.possible_agents})


def test_delta_action_moves_by_max_speed_and_clips_at_limits():
    e = parallel_env(max_steps=200)
    e.reset(seed=0)
    q0 = e.sim.q.copy()
    e.step({a: np.full(7, 0.5, np.float32) for a in e.agents})
    expected = np.minimum(q0 + 0.5 * e.config.max_joint_speed * e.config.dt, JOINT_UPPER)
    np.testing.assert_allclose(e.sim.q, expected)
    for _ in range(100):
        _, _, _, _, infos = e.step({a: np.full(7, 5.0, np.float32) for a in e.agents})  # clipped to 1
    np.testing.assert_allclose(e.sim.q, np.tile(JOINT_UPPER, (2, 1)))
    assert infos["arm_0"]["joints_clipped"] == 7


def test_absolute_action_is_the_paper_form():
    e = parallel_env(action_mode="absolute")
    e.reset(seed=0)
    e.step({"arm_0": -np.ones(7, np.float32), "arm_1": np.ones(7, np.float32)})
    np.testing.assert_allclose(e.sim.q[0], JOINT_LOWER)
    np.testing.assert_allclose(e.sim.q[1], JOINT_UPPER)


BAD_ACTIONS = [
    ({"arm_0": np.zeros(7, np.float32)}, "missing \\['arm_1'\\]"),
    ({"arm_0": np.zeros(7), "arm_1": np.zeros(7), "arm_9": np.zeros(7)}, "unknown \\['arm_9'\\]"),
    ({"arm_0": np.zeros(6), "arm_1": np.zeros(7)}, "'arm_0'.*shape \\(7,\\).*\\(6,\\)"),
    ({"arm_0": np.zeros(7), "arm_1": np.zeros(7, dtype=np.int64)}, "'arm_1'.*float.*int64"),
    ({"arm_0": np.array([np.nan] + [0.0] * 6), "arm_1": np.zeros(7)}, "'arm_0'.*finite.*nan"),
    ({"arm_0": np.zeros(7), "arm_1": np.array([np.inf] * 7)}, "'arm_1'.*finite.*inf"),
    ([np.zeros(7), np.zeros(7)], "dict"),
]


@pytest.mark.parametrize("make", [lambda v: v.astype(np.float16), lambda v: v.astype(np.float32),
                                  lambda v: v.astype(np.longdouble), lambda v: np.repeat(v, 2)[::2]],
                         ids=["float16", "float32", "longdouble", "strided"])
def test_float_actions_of_any_width_or_layout_step_as_their_float64_values(make):
    """The compiled stacking takes float32 and float64 as they are and converts other floats first."""
    rng = np.random.default_rng(3)
    values = {a: make(rng.uniform(-1, 1, 7)) for a in ("arm_0", "arm_1")}
    reference, probe = parallel_env(), parallel_env()
    reference.reset(seed=4)
    probe.reset(seed=4)
    probe.step(values)
    reference.step({a: np.asarray(v, dtype=np.float64) for a, v in values.items()})
    np.testing.assert_array_equal(probe.sim.q, reference.sim.q)


@pytest.mark.parametrize("actions,message", BAD_ACTIONS)
def test_bad_action_is_rejected_and_changes_nothing(actions, message):
    good = {a: np.full(7, 0.2, np.float32) for a in ("arm_0", "arm_1")}
    reference, probe = parallel_env(max_steps=20), parallel_env(max_steps=20)
    reference.reset(seed=5)
    probe.reset(seed=5)
    reference.step(good)
    probe.step(good)
    with pytest.raises(ValueError, match=message):
        probe.step(actions)
    expected, got = reference.step(good), probe.step(good)
    for a, b in zip(expected, got):
        assert a.keys() == b.keys()
        for k in a:
            if isinstance(a[k], dict):
                assert a[k].keys() == b[k].keys()
                assert all(np.array_equal(a[k][x], b[k][x]) for x in a[k])
            else:
                np.testing.assert_array_equal(a[k], b[k])


@pytest.mark.parametrize("overrides,message", [
    ({"bogus": 1}, "unknown env config key.*bogus"),
    ({"collision_threshold": -0.1}, "collision_threshold.*>= 0.*-0.1"),
    ({"task": "juggle"}, "task.*reach.*cross.*track.*juggle"),
    ({"cross_margin": -0.1}, "cross_margin.*>= 0.*-0.1"),
    ({"local_ratio": 0.5}, "env.local_ratio=0.5: this option was retired.*docs/not-adopted.md.*off-value 1.0"),
    ({"observe_target_motion": True}, "env.observe_target_motion=True: this option was retired"),
    ({"observe_joint_motion": 1}, "observe_joint_motion.*true or false.*1"),
    ({"cost_shape": "hinge"}, "env.cost_shape='hinge': this option was retired"),
    ({"task_limit_gain": 1.0}, "env.task_limit_gain=1.0: this option was retired"),
    ({"rewards": {"partner_position_error_l2": {"weight": -1.0}}}, "partner_position_error_l2.*retired"),
    ({"max_steps": 0}, "max_steps.*>= 1"),
    ({"link_radii": [0.1, 0.1]}, "link_radii.*3"),
    ({"base_poses": np.eye(4).tolist()}, "base_poses.*\\(2, 4, 4\\)"),
    ({"base_poses": [np.diag([1.0, 1.0, -1.0, 1.0]).tolist()] * 2}, "proper"),
    ({"rewards": {"nope": {"weight": 1.0}}}, "unknown reward term 'nope'"),
    ({"rewards": {"position_error_tanh": {"weight": 1.0}}}, "position_error_tanh.*std"),
    ({"rewards": {"collision": {"weight": float("nan")}}}, "collision.weight.*finite"),
    ({"dynamics": "dynamic"}, "dynamics must be one of.*kinematic.*torque.*dynamic"),
    ({"dynamics": "torque"}, "dynamics 'torque' makes the joint velocities state: set observe_joint_motion: true"),
    ({"dynamics": "torque", "observe_joint_motion": True, "drive_substeps": 0}, "drive_substeps.*>= 1"),
    ({"dynamics": "torque", "observe_joint_motion": True, "drive_frequency_hz": 0.0}, "drive_frequency_hz.*> 0"),
    ({"dynamics": "torque", "observe_joint_motion": True, "drive_damping_ratio": -1.0}, "drive_damping_ratio.*> 0"),
])
def test_bad_config_is_rejected(overrides, message):
    with pytest.raises(ValueError, match=message):
        parallel_env(**overrides)


def test_bad_render_mode():
    with pytest.raises(ValueError, match="render_mode.*'ascii'"):
        parallel_env(render_mode="ascii")


def test_env_pickles_and_copies():
    import pickle

    e = parallel_env(max_steps=10)
    e.reset(seed=0)
    clone = pickle.loads(pickle.dumps(e))
    twin = copy.deepcopy(e)
    acts = {a: np.full(7, 0.1, np.float32) for a in e.agents}
    r1, r2, r3 = e.step(acts)[1], clone.step(acts)[1], twin.step(acts)[1]
    assert r1 == r2 == r3


def test_given_episode_reproduces_itself():
    e = parallel_env(max_steps=15)
    e.reset(seed=2)
    episode = e.sim.episode
    acts = [{a: np.random.default_rng(k).uniform(-1, 1, 7) for a in e.agents} for k in range(15)]
    first = [e.step(a)[1] for a in acts]
    e.reset(seed=99, options={"episode": episode})
    assert [e.step(a)[1] for a in acts] == first
