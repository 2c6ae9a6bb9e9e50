"""The torque mode's drives: the torch twin equals Pinocchio (its mass matrix, bias and whole env steps), torques
within the limits, joints within theirs, and a drive that follows its targets as designed."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.robot.drives import PinocchioDrives, TorchDrives
from marl_arms.robot.dynamics import DualArmDynamics
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER
from marl_arms.robot.torch_dynamics import TorchDualArmDynamics

BASES = EnvConfig().resolved_base_poses()
DT, SUBSTEPS, FREQUENCY, DAMPING, SPEED = 0.05, 2, 4.0, 1.0, 1.0


def _states(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(JOINT_LOWER, JOINT_UPPER, (n, 2, 7)), rng.normal(0.0, 1.0, (n, 2, 7))


def test_mass_matrix_and_bias_equal_pinocchio() -> None:
    dynamics, twin = DualArmDynamics(BASES), TorchDualArmDynamics(BASES)
    q, qd = _states(200)
    q_t, qd_t = torch.as_tensor(q), torch.as_tensor(qd)
    mass, bias = twin.mass_matrix(q_t).numpy(), twin.bias(q_t, qd_t).numpy()
    for i in range(len(q)):
        for arm, model in enumerate(dynamics.models):
            data = model.createData()
            upper = pin.crba(model, data, q[i, arm])
            np.testing.assert_allclose(mass[i, arm], np.triu(upper) + np.triu(upper, 1).T, atol=1e-12, rtol=0)
            np.testing.assert_allclose(bias[i, arm], pin.nonLinearEffects(model, data, q[i, arm], qd[i, arm]),
                                       atol=1e-12, rtol=0)
    assert np.allclose(mass, mass.swapaxes(-1, -2)) and (np.linalg.eigvalsh(mass) > 0).all()


def _drive_pair() -> tuple[PinocchioDrives, TorchDrives]:
    return (PinocchioDrives(DualArmDynamics(BASES), DT, SUBSTEPS, FREQUENCY, DAMPING, SPEED),
            TorchDrives(TorchDualArmDynamics(BASES), DT, SUBSTEPS, FREQUENCY, DAMPING, SPEED))


@pytest.mark.parametrize("seed, steps", [(0, 40), pytest.param(1, 100, marks=pytest.mark.slow),
                                         pytest.param(2, 100, marks=pytest.mark.slow)])
def test_twin_equals_pinocchio_over_random_episodes(seed: int, steps: int) -> None:
    """Random targets (ABA against the twin's mass matrix and solve): equal to 1e-9, torques and joints
    within their limits, and the drives are exercised up to their limits."""
    referee, twin = _drive_pair()
    limits = referee.dynamics.config.array("torque_limits")
    rng = np.random.default_rng(seed)
    q, qd = _states(1, seed)[0][0], np.zeros((2, 7))
    qt, qdt = torch.as_tensor(q), torch.zeros(2, 7, dtype=torch.float64)
    peak = 0.0
    for _ in range(steps):
        target = np.clip(q + rng.uniform(-1, 1, (2, 7)) * DT, JOINT_LOWER, JOINT_UPPER)
        q, qd, tau = referee.step(q, qd, target)
        qt, qdt, taut = twin.step(qt, qdt, torch.as_tensor(target))
        for ours, theirs in ((qt, q), (qdt, qd), (taut, tau)):
            np.testing.assert_allclose(ours.numpy(), theirs, atol=1e-9, rtol=0)
        assert (np.abs(tau) <= limits + 1e-12).all()
        assert ((q >= JOINT_LOWER) & (q <= JOINT_UPPER)).all()
        peak = max(peak, float((np.abs(tau) / limits).max()))
    assert peak > 0.3


def test_a_held_full_delta_action_moves_at_the_speed_limit_and_a_held_target_is_reached() -> None:
    referee, _ = _drive_pair()
    q, qd = np.tile(JOINT_LOWER + 0.2, (2, 1)), np.zeros((2, 7))
    for _ in range(20):  # target one full delta step ahead (max_joint_speed 1 rad/s)
        q_next, qd, _ = referee.step(q, qd, np.clip(q + 1.0 * DT, JOINT_LOWER, JOINT_UPPER))
        speed, q = (q_next - q) / DT, q_next
    assert np.abs(speed - 1.0).max() < 0.1
    target = q.copy()
    for _ in range(10):
        q, qd, _ = referee.step(q, qd, target)
    assert np.abs(q - target).max() < 1e-3 and np.abs(qd).max() < 1e-2


def test_a_joint_driven_past_its_limit_stops_on_it() -> None:
    referee, _ = _drive_pair()
    q = np.tile(0.5 * (JOINT_LOWER + JOINT_UPPER), (2, 1))
    q[0, 1] = JOINT_UPPER[1] - 0.01
    qd = np.zeros((2, 7))
    qd[0, 1] = 5.0  # flying into the limit
    q, qd, _ = referee.step(q, qd, q.copy())
    assert q[0, 1] <= JOINT_UPPER[1] and qd[0, 1] <= 0.0
