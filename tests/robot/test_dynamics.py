"""The Pinocchio model of :mod:`marl_arms.robot.dynamics`: Table 1's frames, the iiwa-scaled inertia in place, the
inverse dynamics of executed steps, and clear errors for bad parameters."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from marl_arms.config import EnvConfig
from marl_arms.robot.dynamics import (
    IIWA7_COM_ALONG,
    IIWA7_MASSES,
    IIWA7_TORQUE_LIMITS,
    SCALE,
    DualArmDynamics,
    DynamicsConfig,
    build_model,
    finite_differences,
    friction_torque,
)
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, NUM_JOINTS, forward_kinematics

BASE_POSES = EnvConfig().resolved_base_poses()
DT = EnvConfig().dt


def random_q(n: int, seed: int = 0) -> np.ndarray:
    """Configurations within Table 1's ranges. Shape: (n, 2, 7)."""
    return np.random.default_rng(seed).uniform(JOINT_LOWER, JOINT_UPPER, (n, 2, NUM_JOINTS))


@pytest.mark.parametrize("arm", [0, 1])
def test_model_frames_are_the_forward_kinematics(arm: int) -> None:
    model = build_model(base_pose=BASE_POSES[arm])
    data = model.createData()
    for q in random_q(50, seed=arm)[:, arm]:
        pin.framesForwardKinematics(model, data, q)
        frames = forward_kinematics(q, BASE_POSES[arm])
        for k in range(NUM_JOINTS + 1):
            np.testing.assert_allclose(data.oMf[model.getFrameId(f"frame_{k}")].homogeneous, frames[k], rtol=0,
                                       atol=1e-12, err_msg=f"frame_{k}")
        np.testing.assert_allclose(data.oMf[model.getFrameId("end_effector")].homogeneous, frames[NUM_JOINTS],
                                   rtol=0, atol=1e-12)


def world_coms(q: np.ndarray, base_pose: np.ndarray, config: DynamicsConfig) -> np.ndarray:
    """Each body's COM in the world from Table 1's FK and the config's COM in DH frame k. Shape: (7, 3)."""
    frames = forward_kinematics(q, base_pose)
    return np.stack([frames[k + 1, :3, :3] @ config.array("coms")[k] + frames[k + 1, :3, 3]
                     for k in range(NUM_JOINTS)])


def test_coms_sit_on_the_iiwa_fractions_of_table1_segments_for_any_q() -> None:
    config = DynamicsConfig()
    for q in random_q(20, seed=3)[:, 0]:
        frames = forward_kinematics(q, BASE_POSES[0])
        for k, (start, fraction) in enumerate(IIWA7_COM_ALONG):
            on_segment = (1 - fraction) * frames[start, :3, 3] + fraction * frames[start + 1, :3, 3]
            np.testing.assert_allclose(world_coms(q, BASE_POSES[0], config)[k], on_segment, atol=1e-12)


def gravity_by_virtual_work(q: np.ndarray, base_pose: np.ndarray, config: DynamicsConfig) -> np.ndarray:
    """``τ_i = −Σ_{k≥i} m_k g · (z_{i−1} × (p_k − o_{i−1}))`` from Table 1's FK alone (no Pinocchio). Shape: (7,)."""
    frames, coms, masses = forward_kinematics(q, base_pose), world_coms(q, base_pose, config), config.array("masses")
    g = np.array([0.0, 0.0, -config.gravity])
    tau = np.zeros(NUM_JOINTS)
    for i in range(NUM_JOINTS):
        axis, origin = frames[i, :3, 2], frames[i, :3, 3]
        tau[i] = -sum(masses[k] * g @ np.cross(axis, coms[k] - origin) for k in range(i, NUM_JOINTS))
    return tau


def test_a_static_arm_needs_exactly_its_gravity_torque() -> None:
    dynamics = DualArmDynamics(BASE_POSES)
    q0 = random_q(1, seed=4)[0]
    qd, qdd, tau = dynamics.trajectory_torques(np.broadcast_to(q0, (6, 2, NUM_JOINTS)), DT)
    assert qd.shape == qdd.shape == tau.shape == (5, 2, NUM_JOINTS)
    assert not qd.any() and not qdd.any()
    for arm in range(2):
        expected = gravity_by_virtual_work(q0[arm], BASE_POSES[arm], dynamics.config)
        assert np.abs(expected).max() > 1.0  # the shoulder holds the arm up
        np.testing.assert_allclose(tau[:, arm], np.broadcast_to(expected, (5, NUM_JOINTS)), rtol=0, atol=1e-10)


def test_gravity_scales_with_g_and_vanishes_without_it() -> None:
    q = random_q(3, seed=5)
    earth = DualArmDynamics(BASE_POSES).gravity_torques(q)
    moon = DualArmDynamics(BASE_POSES, DynamicsConfig(gravity=1.62)).gravity_torques(q)
    np.testing.assert_allclose(moon, earth * 1.62 / 9.81, rtol=1e-12, atol=1e-12)
    assert np.abs(DualArmDynamics(BASE_POSES, DynamicsConfig(gravity=0.0)).gravity_torques(q)).max() <= 1e-12


def test_finite_differences_are_the_envs_step_velocity_and_the_change_between_steps() -> None:
    w = np.linspace(-1.0, 1.0, NUM_JOINTS)
    q = np.stack([t * DT * w for t in range(5)])[:, None].repeat(2, 1)  # from rest to a constant speed
    qd, qdd = finite_differences(q, DT)
    np.testing.assert_allclose(qd, np.broadcast_to(w, qd.shape), atol=1e-12)
    np.testing.assert_allclose(qdd[0], np.broadcast_to(w / DT, qdd[0].shape), atol=1e-9)
    np.testing.assert_allclose(qdd[1:], 0.0, atol=1e-9)
    _, started = finite_differences(q, DT, qd0=np.broadcast_to(w, (2, NUM_JOINTS)))
    np.testing.assert_allclose(started, 0.0, atol=1e-9)  # already at that speed: no acceleration


def test_trajectory_torques_reproduce_the_steps_under_forward_dynamics() -> None:
    """Semi-implicit Euler with Pinocchio's ABA (a different algorithm than RNEA) and the friction at the new
    velocity, driven by the returned torques, walks the same steps."""
    dynamics = DualArmDynamics(BASE_POSES)
    rng = np.random.default_rng(6)
    steps = np.cumsum(rng.uniform(-0.05, 0.05, (20, 2, NUM_JOINTS)), 0)
    q = np.concatenate([random_q(1, seed=6), random_q(1, seed=6) + steps])
    qd, _, tau = dynamics.trajectory_torques(q, DT)
    for arm, model in enumerate(dynamics.models):
        data, position, velocity = model.createData(), q[0, arm].copy(), np.zeros(NUM_JOINTS)
        for t in range(len(tau)):
            applied = tau[t, arm] - friction_torque(qd[t, arm], dynamics.config)
            velocity = velocity + DT * pin.aba(model, data, position, velocity, applied)
            position = position + DT * velocity
        np.testing.assert_allclose(position, q[-1, arm], rtol=0, atol=1e-9)


def test_friction_opposes_motion_and_is_zero_at_rest() -> None:
    config = DynamicsConfig()
    qd = np.linspace(-1.0, 1.0, 2 * NUM_JOINTS).reshape(2, NUM_JOINTS)
    friction = friction_torque(qd, config)
    assert (np.sign(friction) == np.sign(qd)).all()
    assert not friction_torque(np.zeros(NUM_JOINTS), config).any()
    fast = friction_torque(np.full(NUM_JOINTS, 1.0), config)  # 100 x the smoothing speed: Coulomb at its level
    np.testing.assert_allclose(fast, config.array("viscous") + config.array("coulomb"), rtol=1e-12)


def test_defaults_are_the_iiwa7_scaled_by_geometric_similarity() -> None:
    config = DynamicsConfig()
    np.testing.assert_allclose(config.array("masses"), SCALE**3 * np.array(IIWA7_MASSES), rtol=1e-12)
    np.testing.assert_allclose(config.array("torque_limits"), SCALE**4 * np.array(IIWA7_TORQUE_LIMITS), rtol=1e-12)
    model = build_model(config)
    np.testing.assert_allclose(model.upperEffortLimit, config.array("torque_limits"))
    np.testing.assert_allclose(model.damping, config.array("viscous"))
    np.testing.assert_allclose(model.upperDryFrictionLimit, config.array("coulomb"))
    # like the iiwa, the arm's own weight takes a good share of the shoulder's drives and never all of it
    share = np.abs(DualArmDynamics(BASE_POSES).gravity_torques(random_q(500, seed=7))) / config.array("torque_limits")
    assert 0.1 < share.max() < 0.5


def _with(**changes: object) -> dict:
    """The default config's fields with some changed (as keyword arguments)."""
    fields = {f.name: getattr(DynamicsConfig(), f.name) for f in dataclasses.fields(DynamicsConfig)}
    return {**fields, **changes}


def _replaced(field: str, k: int, value: object) -> tuple:
    entries = list(getattr(DynamicsConfig(), field))
    entries[k] = value
    return tuple(entries)


@pytest.mark.parametrize(("changes", "message"), [
    ({"masses": _replaced("masses", 2, 0.0)}, r"masses\[2\] must be > 0 kg, got 0.0"),
    ({"masses": _replaced("masses", 0, -1.0)}, r"masses\[0\] must be > 0 kg, got -1.0"),
    ({"torque_limits": _replaced("torque_limits", 6, 0.0)}, r"torque_limits\[6\] must be > 0 N m, got 0.0"),
    ({"inertias": _replaced("inertias", 4, ((1e-3, 0, 0), (0, -1e-3, 0), (0, 0, 1e-3)))},
     r"inertias\[4\] must be positive definite .*principal moments \[-0.001"),
    ({"inertias": _replaced("inertias", 1, ((1e-3, 2e-3, 0), (0, 1e-3, 0), (0, 0, 1e-3)))},
     r"inertias\[1\] must be symmetric"),
    ({"inertias": _replaced("inertias", 3, ((1e-3, 0, 0), (0, 1e-3, 0), (0, 0, 3e-3)))},
     r"inertias\[3\] is not a rigid body's"),
    ({"masses": (1.0,) * 6}, r"masses must have shape \(7,\)"),
    ({"coulomb": _replaced("coulomb", 0, -0.1)}, r"coulomb must be >= 0"),
    ({"viscous": _replaced("viscous", 5, float("nan"))}, r"viscous must be finite"),
    ({"coulomb_speed": 0.0}, r"coulomb_speed must be a finite number > 0"),
    ({"gravity": -9.81}, r"gravity must be a finite number >= 0"),
])
def test_bad_parameters_are_refused_by_name(changes: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        DynamicsConfig(**_with(**changes))
