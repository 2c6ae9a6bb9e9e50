"""The effort metrics of :mod:`marl_arms.evaluation.effort` and their place in the evaluation records and JSON."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs.parallel_env import AGENTS
from marl_arms.evaluation.effort import (
    REST_SPEED,
    effort,
    mechanical_energy,
    peak_torque_share,
    time_to_rest,
    torque_limit_steps,
)
from marl_arms.evaluation.episodes import evaluate, run_episodes, summarise
from marl_arms.evaluation.metrics import jsonable
from marl_arms.robot.dynamics import DualArmDynamics, DynamicsConfig

CONFIG = EnvConfig(max_steps=10)
LIMITS = DynamicsConfig().array("torque_limits")
EFFORT_KEYS = ("energy_j_mean", "effort_mean", "peak_torque_share_mean", "torque_limit_steps_mean",
               "time_to_rest_steps_mean")


def still(obs: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Never moves. Shape: (E, 2, 7)."""
    return np.zeros((obs.shape[0], 2, 7))


def towards_the_other_arm(obs: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Drives each arm's joints towards the other's for 6 steps of full speed and less, then nothing is left."""
    q = state[:, :14].reshape(-1, 2, 7)
    return np.clip(3.0 * (q[:, ::-1] - q), -1.0, 1.0)


def snap_to_grid(obs: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Moves every joint to the nearest multiple of 0.25 rad (at most 3 steps at full speed), then rests there."""
    q = state[:, :14].reshape(-1, 2, 7)
    return np.clip((np.round(4.0 * q) / 4.0 - q) / (CONFIG.max_joint_speed * CONFIG.dt), -1.0, 1.0)


def hand_made(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Torques (now and then over a limit) and velocities of 3 episodes of 6 steps, episode 1 at rest from step 4."""
    rng = np.random.default_rng(seed)
    tau, qd = rng.uniform(-1.05, 1.05, (6, 3, 7)) * LIMITS, rng.uniform(-1, 1, (6, 3, 7))
    qd[3:, 1] = 0.5 * REST_SPEED
    return tau, qd


def test_the_definitions_step_by_step() -> None:
    tau, qd = hand_made()
    dt = 0.05
    for e in range(3):
        energy = sum(abs(tau[t, e, i] * qd[t, e, i]) * dt for t in range(6) for i in range(7))
        squared = sum(tau[t, e, i] ** 2 * dt for t in range(6) for i in range(7))
        peak = max(abs(tau[t, e, i]) / LIMITS[i] for t in range(6) for i in range(7))
        over = sum(any(abs(tau[t, e, i]) > LIMITS[i] for i in range(7)) for t in range(6))
        rest = max([t + 1 for t in range(6) if (abs(qd[t, e]) > REST_SPEED).any()], default=0)
        assert mechanical_energy(tau, qd, dt)[e] == pytest.approx(energy, rel=1e-12)
        assert effort(tau, dt)[e] == pytest.approx(squared, rel=1e-12)
        assert peak_torque_share(tau, LIMITS)[e] == pytest.approx(peak, rel=1e-12)
        assert torque_limit_steps(tau, LIMITS)[e] == over
        assert time_to_rest(qd)[e] == rest
    assert time_to_rest(qd)[1] == 3 and 0 < torque_limit_steps(tau, LIMITS).max() < 6


def test_constant_torque_and_speed() -> None:
    """One joint pushing ``τ`` at speed ``v`` for T steps: energy ``|τ v| T dt``, effort ``τ² T dt``."""
    tau, qd, steps, dt = np.zeros((8, 1, 7)), np.zeros((8, 1, 7)), 8, 0.05
    tau[:, 0, 3], qd[:, 0, 3] = -4.0, 0.5
    assert mechanical_energy(tau, qd, dt)[0] == pytest.approx(4.0 * 0.5 * steps * dt)
    assert effort(tau, dt)[0] == pytest.approx(16.0 * steps * dt)
    assert time_to_rest(qd)[0] == steps
    assert time_to_rest(np.zeros_like(qd))[0] == 0


def test_torch_gives_numpys_figures() -> None:
    tau, qd = hand_made(seed=1)
    tt, tq = torch.as_tensor(tau), torch.as_tensor(qd)
    for mine, theirs in ((mechanical_energy(tau, qd, 0.05), mechanical_energy(tt, tq, 0.05)),
                         (effort(tau, 0.05), effort(tt, 0.05)),
                         (peak_torque_share(tau, LIMITS), peak_torque_share(tt, LIMITS)),
                         (torque_limit_steps(tau, LIMITS), torque_limit_steps(tt, LIMITS)),
                         (time_to_rest(qd), time_to_rest(tq))):
        np.testing.assert_allclose(theirs.numpy(), mine, rtol=1e-12)


def test_a_still_controller_spends_no_energy_and_holds_its_gravity_torque() -> None:
    rec = run_episodes(still, CONFIG, episodes=3, seed=7)
    gravity = DualArmDynamics(CONFIG.resolved_base_poses()).gravity_torques(rec.last_q)  # (3, 2, 7)
    assert not rec.energy.any() and not rec.time_to_rest.any() and not rec.torque_limit_steps.any()
    np.testing.assert_allclose(rec.effort, CONFIG.max_steps * CONFIG.dt * (gravity**2).sum(-1), rtol=1e-12)
    np.testing.assert_allclose(rec.peak_torque_share, (np.abs(gravity) / LIMITS).max(-1), rtol=1e-12)
    assert rec.effort.min() > 0.0


def test_the_evaluation_folds_the_trajectory_torques() -> None:
    """Step by step in the evaluation = :meth:`DualArmDynamics.trajectory_torques` on the whole episode."""
    frames: list[np.ndarray] = []
    rec = run_episodes(snap_to_grid, CONFIG, episodes=3, seed=40,
                       on_frame=lambda envs, t: frames.append(np.stack([e.sim.q for e in envs])))
    q = np.stack(frames)  # (T + 1, E, 2, 7)
    dynamics = DualArmDynamics(CONFIG.resolved_base_poses())
    for e in range(3):
        qd, _, tau = dynamics.trajectory_torques(q[:, e], CONFIG.dt)
        np.testing.assert_allclose(rec.energy[e], mechanical_energy(tau, qd, CONFIG.dt), rtol=1e-12)
        np.testing.assert_allclose(rec.effort[e], effort(tau, CONFIG.dt), rtol=1e-12)
        np.testing.assert_allclose(rec.peak_torque_share[e], peak_torque_share(tau, LIMITS), rtol=1e-12)
        np.testing.assert_array_equal(rec.time_to_rest[e], time_to_rest(qd))
        both = tau.reshape(len(tau), 14)
        assert rec.torque_limit_steps_any[e] == torque_limit_steps(both, np.tile(LIMITS, 2))
    assert rec.energy.min() > 0.0 and 0 < rec.time_to_rest.max() < CONFIG.max_steps


def test_eval_json_has_the_effort_keys_per_arm_and_for_the_episode() -> None:
    weak = DynamicsConfig(torque_limits=tuple(0.2 * LIMITS))  # the shoulder cannot hold the arm: limits exceeded
    metrics = evaluate(towards_the_other_arm, CONFIG, episodes=3, seed=40, dynamics=weak)
    rec = run_episodes(towards_the_other_arm, CONFIG, episodes=3, seed=40, dynamics=weak)
    assert jsonable(summarise(rec, CONFIG)) == jsonable(metrics)
    arms = [metrics["per_arm"][a] for a in AGENTS]
    for key in EFFORT_KEYS:
        assert key in metrics and all(key in arm for arm in arms)
    assert metrics["energy_j_mean"] == pytest.approx(sum(arm["energy_j_mean"] for arm in arms))
    assert metrics["effort_mean"] == pytest.approx(sum(arm["effort_mean"] for arm in arms))
    assert metrics["peak_torque_share_mean"] == pytest.approx(rec.peak_torque_share.max(-1).mean())
    assert metrics["time_to_rest_steps_mean"] == pytest.approx(rec.time_to_rest.max(-1).mean())
    assert metrics["peak_torque_share_mean"] > 1.0
    most = max(arm["torque_limit_steps_mean"] for arm in arms)
    assert 0 < most <= metrics["torque_limit_steps_mean"] <= sum(arm["torque_limit_steps_mean"] for arm in arms)
    default = evaluate(towards_the_other_arm, CONFIG, episodes=3, seed=40)
    assert default["peak_torque_share_mean"] == pytest.approx(0.2 * metrics["peak_torque_share_mean"])
    kinematic = lambda m: jsonable({k: v for k, v in m.items() if k not in EFFORT_KEYS and k != "per_arm"})  # noqa: E731
    assert kinematic(default) == kinematic(metrics)  # the dynamics price the motion, they do not change it
