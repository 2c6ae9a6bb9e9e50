"""Torque-driven arms: model-based joint drives on the policy's joint targets, integrated with the forward dynamics.

The env's ``dynamics: torque`` mode (:class:`marl_arms.config.EnvConfig`). A policy's action still names a joint
target ``q*`` (the kinematic mode's next joints, :meth:`marl_arms.envs.simulator.DualArmSim.next_q`), and each arm's
drives follow it with the computed-torque law (inverse-dynamics control, Siciliano et al., *Robotics*, §8.5.2), their
torques clipped to the drives' limits:

    τ = clip(M(q) (ω² (r(τ) − q) + 2 ζ ω (v − q̇)) + h(q, q̇), −τ_max, τ_max),   r(τ) = q_t + v τ

with a reference that ramps from the joints ``q_t`` where the step began at ``v = clip((q* − q_t) / dt,
±max_joint_speed)`` (a full ``delta`` action is the speed limit, as in the kinematic mode; an ``absolute`` target
further than a step away is approached at that limit), the mass matrix ``M`` and the Coriolis, centrifugal and
gravity torques ``h``. Below the torque limits every joint then tracks the reference as a decoupled second-order
system of natural frequency ``ω`` and damping ratio ``ζ`` in any configuration; at a limit the arm is as slow as its
drives make it. Why a law on targets and not the policy's torques directly: the action keeps its meaning and scale
in both modes (a policy, the IK reference and the planner drive either), and a 20 Hz policy that had to hold the arms
up against gravity would spend its training on that. (A PD law with gravity compensation and gains scaled by ``M``'s
diagonal was tried first: the coupling between the joints made it unstable at useful gains; a reference that jumped
to ``q*`` at once overshot the speed limit by a third.)

Each env step holds the target and integrates ``substeps`` semi-implicit Euler steps of ``h = dt / substeps``
(``q̇ += h q̈``, ``q += h q̇``, ``q̈ = M(q)⁻¹ (τ − h(q, q̇))``), recomputing the torque each substep (a drive's servo loop
runs faster than its policy). A joint that passes a limit stops on it (its velocity outwards is zeroed). The drives
compensate their own joint friction (a torque-controlled joint's inner loop does), so the friction of
:class:`~marl_arms.robot.dynamics.DynamicsConfig` is not simulated; the evaluation still prices it.

:class:`PinocchioDrives` (numpy, ``pin.aba``: the ParallelEnv's, the referee) and :class:`TorchDrives` (the batched
twin: the mass matrix from the torch RNEA and a linear solve, a different algorithm) share :func:`drive_torques` and
:func:`integrate`, and agree to 1e-9 in float64 (``tests/robot/test_drives.py``).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import torch

from marl_arms.backend import Array, as_like, namespace
from marl_arms.robot.dynamics import DualArmDynamics
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, NUM_JOINTS
from marl_arms.robot.torch_dynamics import TorchDualArmDynamics


def drive_gains(frequency_hz: float, damping_ratio: float) -> tuple[float, float]:
    """``(ω², 2 ζ ω)`` of a drive of natural frequency ``frequency_hz`` (Hz) and damping ratio ``damping_ratio``."""
    omega = 2.0 * math.pi * frequency_hz
    return omega * omega, 2.0 * damping_ratio * omega


def drive_torques(mass: Array, bias: Array, q: Array, qd: Array, q_target: Array, qd_target: Array,
                  gains: tuple[float, float], limits: Array) -> Array:
    """The drives' joint torques, the computed-torque law of the module's docstring (numpy or torch).

    Args:
        mass: Each arm's mass matrix (kg m²). Shape: (..., 2, 7, 7).
        bias: Its Coriolis, centrifugal and gravity torques ``h(q, q̇)`` (N m). Shape: (..., 2, 7).
        q: Joints (rad). Shape: (..., 2, 7).
        qd: Joint velocities (rad/s). Shape: (..., 2, 7).
        q_target: The step's joint targets (rad). Shape: (..., 2, 7).
        qd_target: The step's velocity reference (rad/s). Shape: (..., 2, 7).
        gains: ``(ω², 2 ζ ω)`` (:func:`drive_gains`).
        limits: Torque limits (N m). Shape: (7,).

    Returns:
        Torques within ``±limits`` (N m). Shape: (..., 2, 7).
    """
    stiffness, damping = gains
    command = stiffness * (q_target - q) + damping * (qd_target - qd)
    tau = (mass * command[..., None, :]).sum(-1) + bias
    limits = as_like(limits, tau)
    return namespace(tau).clip(tau, -limits, limits)


def reference_velocity(q: Array, q_target: Array, dt: float, max_speed: float) -> Array:
    """The step's velocity reference: the target's offset covered in one step, within ``±max_speed`` (numpy or
    torch). Shapes: (..., 7) in and out (rad, rad/s)."""
    v = (q_target - q) / dt
    return namespace(v).clip(v, -max_speed, max_speed)


def integrate(q: Array, qd: Array, qdd: Array, h: float) -> tuple[Array, Array]:
    """One semi-implicit Euler substep, stopping at the joint limits (numpy or torch).

    Args:
        q: Joints (rad). Shape: (..., 7).
        qd: Joint velocities (rad/s). Shape: (..., 7).
        qdd: Joint accelerations (rad/s²). Shape: (..., 7).
        h: The substep (s).

    Returns:
        ``(q, q̇)`` after the substep: a joint past a limit sits on it with no velocity outwards. Shapes: (..., 7).
    """
    xp = namespace(q)
    lower, upper = as_like(JOINT_LOWER, q), as_like(JOINT_UPPER, q)
    qd = qd + h * qdd
    q = q + h * qd
    stopped = ((q <= lower) & (qd < 0)) | ((q >= upper) & (qd > 0))
    return xp.clip(q, lower, upper), xp.where(stopped, xp.zeros_like(qd), qd)


class PinocchioDrives:
    """The drives of both arms with Pinocchio (the ParallelEnv's, the referee of :class:`TorchDrives`).

    Args:
        dynamics: Both arms' models.
        dt: The env step (s).
        substeps: Substeps per env step.
        frequency_hz: The drives' natural frequency (Hz).
        damping_ratio: Their damping ratio.
        max_speed: The largest speed of the reference (rad/s: the env's ``max_joint_speed``).
    """

    def __init__(self, dynamics: DualArmDynamics, dt: float, substeps: int, frequency_hz: float,
                 damping_ratio: float, max_speed: float) -> None:
        self.dynamics, self.dt, self.h, self.substeps = dynamics, dt, dt / substeps, substeps
        self.max_speed = max_speed
        self.gains = drive_gains(frequency_hz, damping_ratio)
        self.limits = dynamics.config.array("torque_limits")
        self._datas = [m.createData() for m in dynamics.models]

    def step(self, q: np.ndarray, qd: np.ndarray, q_target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One env step towards ``q_target``.

        Args:
            q: Joints (rad). Shape: (2, 7).
            qd: Joint velocities (rad/s). Shape: (2, 7).
            q_target: Joint targets (rad). Shape: (2, 7).

        Returns:
            ``(q, q̇, mean torque over the substeps)``, each of shape (2, 7).
        """
        q, qd = np.array(q, dtype=np.float64), np.array(qd, dtype=np.float64)
        start, qd_target = q, reference_velocity(q, q_target, self.dt, self.max_speed)
        applied = np.zeros((2, NUM_JOINTS))
        pairs = list(zip(self.dynamics.models, self._datas))
        for k in range(self.substeps):
            mass, bias = np.empty((2, NUM_JOINTS, NUM_JOINTS)), np.empty((2, NUM_JOINTS))
            for arm, (model, data) in enumerate(pairs):
                upper = pin.crba(model, data, q[arm])  # the upper triangle
                mass[arm] = np.triu(upper) + np.triu(upper, 1).T
                bias[arm] = pin.nonLinearEffects(model, data, q[arm], qd[arm])
            tau = drive_torques(mass, bias, q, qd, start + qd_target * (k * self.h), qd_target, self.gains,
                                self.limits)
            qdd = np.stack([pin.aba(model, data, q[arm], qd[arm], tau[arm]) for arm, (model, data) in enumerate(pairs)])
            q, qd = integrate(q, qd, qdd, self.h)
            applied += tau
        return q, qd, applied / self.substeps


class TorchDrives:
    """The drives of both arms batched in torch: the twin of :class:`PinocchioDrives`.

    The mass matrix comes from seven RNEAs of unit accelerations with no velocity and no gravity, whose constant
    zeros drop out (:meth:`~marl_arms.robot.torch_dynamics.TorchRNEA.mass_matrix`), the bias from one RNEA with no
    acceleration.

    Args:
        dynamics: The torch twin of both arms' models (its dtype and device).
        dt, substeps, frequency_hz, damping_ratio, max_speed: As :class:`PinocchioDrives`.
    """

    def __init__(self, dynamics: TorchDualArmDynamics, dt: float, substeps: int, frequency_hz: float,
                 damping_ratio: float, max_speed: float) -> None:
        self.dynamics, self.dt, self.h, self.substeps = dynamics, dt, dt / substeps, substeps
        self.max_speed = max_speed
        self.gains = drive_gains(frequency_hz, damping_ratio)
        self.limits = dynamics.torque_limits

    def step(self, q: torch.Tensor, qd: torch.Tensor, q_target: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One env step towards ``q_target``; shapes (..., 2, 7) in and out, as :meth:`PinocchioDrives.step`."""
        applied, start, qd_target = torch.zeros_like(q), q, reference_velocity(q, q_target, self.dt, self.max_speed)
        for k in range(self.substeps):
            mass, bias = self.dynamics.mass_matrix(q), self.dynamics.bias(q, qd)
            tau = drive_torques(mass, bias, q, qd, start + qd_target * (k * self.h), qd_target, self.gains,
                                self.limits)
            qdd = torch.linalg.solve(mass, tau - bias)
            q, qd = integrate(q, qd, qdd, self.h)
            applied = applied + tau
        return q, qd, applied / self.substeps
