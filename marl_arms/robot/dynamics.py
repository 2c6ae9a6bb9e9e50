"""Rigid-body dynamics of the paper's arm with Pinocchio: Table 1's chain with the inertia of a scaled KUKA iiwa 7.

The paper gives no inertial data, so the model borrows a real arm's. The **KUKA LBR iiwa 7 R800** has Table 1's
structure exactly: seven revolute joints as shoulder (3 axes through one point), elbow, forearm roll and wrist, with
the upper arm and forearm rolling about their own axes; it is the collaborative 7-DOF arm nearest in size whose
inertial model is public (docs/dynamics.md). Its segments (shoulder → elbow → wrist → flange: 0.400, 0.400,
0.126 m, :data:`IIWA7_SEGMENTS`) are longer than Table 1's (0.30, 0.25, 0.10 m), so its parameters are scaled by
geometric similarity with ``s = 0.65 / 0.926 = 0.70`` (:data:`SCALE`, reach over reach): masses by ``s³``, inertias by
``s⁵``, torque limits and friction by ``s⁴`` (gravity torque ``m g l``), which keeps the iiwa's ratio of self-weight
torque to torque limit.

=================  ==================================================================================================
masses             Drake's ``iiwa7_no_collision.sdf`` (RobotLocomotion/drake, ``manipulation/models/iiwa_description``),
                   links 1–7, times ``s³``: 5.27 kg per arm
centres of mass    the iiwa link's COM as a fraction along the segment it sits on (upper arm, forearm, hand), placed on
                   Table 1's segment; the lateral offsets of a few cm are left out; links 1 and 6 (iiwa: 7 cm below
                   the shoulder, 3 mm past the wrist) at the shoulder and the wrist
inertias           the same SDF's principal moments about the COM, times ``s⁵``; the moment about the link's own joint
                   axis (the iiwa's ``izz``) about Table 1's joint axis
torque limits      KUKA's iiwa 7 R800 data sheet, 176, 176, 110, 110, 110, 40, 40 N m, times ``s⁴``
viscous friction   iiwa_stack's ``iiwa7.xacro`` joint damping, 0.5 N m s/rad, times ``s⁴``
Coulomb friction   no identified iiwa friction is public: the Franka Emika Panda's (Gaz et al., "Dynamic
                   Identification of the Franka Emika Panda Robot With Retrieval of Feasible Parameters Using
                   Penalty-Based Optimization", IEEE RA-L 2019): half the step ``FI_1`` of its sigmoid, scaled by
                   ``(0.65 / 0.807)⁴``; smoothed as ``f_c tanh(q̇ / 0.01 rad/s)`` so that an arm at rest feels none
=================  ==================================================================================================

Rotor inertia (armature) is not modelled. Frames: joint ``k`` turns about ``z_{k-1}`` of Table 1's DH frames; body
``k`` (moved by joint ``k``) carries DH frame ``k``, in which its COM and inertia are given. Gravity points along the
world's −z; each arm's model carries its base pose, which turns gravity into its base frame. The model's frames
``frame_0`` .. ``frame_7`` are :func:`marl_arms.robot.kinematics.forward_kinematics`'s, to 1e-12
(``tests/robot/test_dynamics.py``).

Inverse dynamics of an executed motion (:meth:`DualArmDynamics.trajectory_torques`): the env's steps ``q_0 .. q_T``
give ``q̇_t = (q_t − q_{t−1}) / dt`` over each step (the env's own joint velocity) and ``q̈_t = (q̇_t − q̇_{t−1}) / dt``
between steps (``q̇_0 = 0``: an episode starts at rest), and ``τ_t = M(q_{t−1}) q̈_t + h(q_{t−1}, q̇_{t−1}) + f(q̇_t)``:
the torques with which a semi-implicit Euler step (``q̇ += q̈ dt``, ``q += q̇ dt``, friction at the new velocity)
reproduces the env's step exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from marl_arms.backend import Array, as_like, namespace
from marl_arms.robot.kinematics import (
    DH_A,
    DH_ALPHA,
    DH_D,
    DH_THETA_OFFSET,
    JOINT_LOWER,
    JOINT_UPPER,
    NUM_JOINTS,
    REACH,
    forward_kinematics,
)

IIWA7_SEGMENTS = (0.400, 0.400, 0.126)
"""KUKA LBR iiwa 7 R800: shoulder → elbow, elbow → wrist, wrist → flange (m)."""
IIWA7_MASSES = (2.7025, 2.7258, 3.175, 2.73, 1.69, 1.8, 0.4)
"""Links 1–7 of Drake's ``iiwa7_no_collision.sdf`` (kg)."""
IIWA7_MOMENTS = ((0.0171, 0.0163, 0.006), (0.0170, 0.0162, 0.0061), (0.025, 0.0238, 0.0076),
                 (0.017, 0.0162, 0.0061), (0.01, 0.0087, 0.00449), (0.0051, 0.0049, 0.0035),
                 (0.0004, 0.0004, 0.0005))
"""The same file's ``(ixx, iyy, izz)`` about each link's COM, ``z`` along the link's joint axis (kg m²)."""
IIWA7_COM_ALONG = ((2, 0.0), (2, 0.167), (2, 0.776), (4, 0.168), (4, 0.651), (6, 0.0), (6, 0.872))
"""Each link's COM as ``(s, f)``: at fraction ``f`` of the segment from DH frame ``s``'s origin to frame ``s + 1``'s
(2: upper arm, 4: forearm, 6: hand), read from the same file's link and COM poses."""
IIWA7_TORQUE_LIMITS = (176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0)
"""KUKA LBR iiwa 7 R800 data sheet, axes A1–A7 (N m)."""
IIWA7_VISCOUS = 0.5
"""iiwa_stack's ``iiwa7.xacro`` joint damping (N m s/rad)."""
PANDA_REACH = 0.316 + 0.384 + 0.107
"""Franka Emika Panda: shoulder → elbow → wrist → flange (m, its DH ``d_3``, ``d_5``, ``d_F``)."""
PANDA_FRICTION_STEP = (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489)
"""Gaz et al. (RA-L 2019), the Panda's identified friction ``φ_1`` per joint: the height of its sigmoid (N m)."""

SCALE = REACH / sum(IIWA7_SEGMENTS)
"""Geometric scale from the iiwa 7 to Table 1's arm (reach over reach, ~0.70)."""
GRAVITY = 9.81
"""Gravitational acceleration along the world's −z (m/s²)."""
COULOMB_SPEED = 0.01
"""Joint speed at which the smoothed Coulomb friction reaches 76 % (tanh 1) of its level (rad/s)."""


def _rounded(value: float) -> float:
    """cos/sin of Table 1's right angles with their 6e-17 rounded to 0."""
    return round(value, 15)


def joint_axes() -> np.ndarray:
    """Joint ``k``'s axis ``z_{k-1}`` in DH frame ``k``: ``(0, sin α_k, cos α_k)``. Shape: (7, 3)."""
    return np.array([[0.0, _rounded(math.sin(a)), _rounded(math.cos(a))] for a in DH_ALPHA])


def link_levers() -> np.ndarray:
    """Origin ``k − 1`` → origin ``k`` in DH frame ``k``: ``(a_k, d_k sin α_k, d_k cos α_k)`` (m). Shape: (7, 3)."""
    axes = joint_axes()
    return np.stack([DH_A, DH_D * axes[:, 1], DH_D * axes[:, 2]], -1)


def _coms_on_segments(along: tuple[tuple[int, float], ...]) -> tuple[tuple[float, float, float], ...]:
    """The COM of each body in its DH frame, at the given fraction of a Table 1 segment.

    Each point lies on an axis the body carries (the upper arm on joint 3's axis, the forearm on joint 5's, the hand
    in body 7, the shoulder and the wrist on every axis through them), so placing it at ``q = 0`` places it for all q.
    """
    frames = forward_kinematics(np.zeros(NUM_JOINTS))
    coms = []
    for k, (start, fraction) in enumerate(along, start=1):
        point = (1.0 - fraction) * frames[start, :3, 3] + fraction * frames[start + 1, :3, 3]
        local = frames[k, :3, :3].T @ (point - frames[k, :3, 3])
        coms.append(tuple(float(round(x, 15)) + 0.0 for x in local))  # + 0.0: no -0.0
    return tuple(coms)


def _inertias_about_joint_axes(moments: tuple[tuple[float, float, float], ...], scale: float
                               ) -> tuple[tuple[tuple[float, ...], ...], ...]:
    """Inertia matrices in each DH frame ``k`` with the third moment about joint ``k``'s axis, times ``scale``."""
    out = []
    for (ixx, iyy, izz), w in zip(moments, joint_axes()):
        u = np.array([1.0, 0.0, 0.0])  # every joint axis is perpendicular to x_k
        v = np.cross(w, u)
        matrix = scale * (ixx * np.outer(u, u) + iyy * np.outer(v, v) + izz * np.outer(w, w))
        out.append(tuple(tuple(float(x) for x in row) for row in matrix))
    return tuple(out)


DEFAULT_MASSES = tuple(SCALE**3 * m for m in IIWA7_MASSES)
DEFAULT_COMS = _coms_on_segments(IIWA7_COM_ALONG)
DEFAULT_INERTIAS = _inertias_about_joint_axes(IIWA7_MOMENTS, SCALE**5)
DEFAULT_TORQUE_LIMITS = tuple(SCALE**4 * t for t in IIWA7_TORQUE_LIMITS)
DEFAULT_VISCOUS = (SCALE**4 * IIWA7_VISCOUS,) * NUM_JOINTS
DEFAULT_COULOMB = tuple((REACH / PANDA_REACH) ** 4 * 0.5 * c for c in PANDA_FRICTION_STEP)


def _array(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric with shape {shape}, got {value!r}") from exc
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape} (one entry per joint), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _check_inertia(k: int, inertia: np.ndarray) -> None:
    """A body's inertia about its COM: symmetric, positive definite, and its moments obey the triangle inequality."""
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12):
        raise ValueError(f"inertias[{k}] must be symmetric, got {inertia.tolist()}")
    moments = np.linalg.eigvalsh(inertia)
    if moments[0] <= 0.0:
        raise ValueError(f"inertias[{k}] must be positive definite (every principal moment > 0 kg m²), got "
                         f"principal moments {moments.tolist()}")
    if moments[2] > moments[0] + moments[1] + 1e-12:
        raise ValueError(f"inertias[{k}] is not a rigid body's: its largest principal moment {moments[2]!r} exceeds "
                         f"the sum of the other two {moments[0] + moments[1]!r} (triangle inequality)")


@dataclass(frozen=True)
class DynamicsConfig:
    """Inertia, friction and torque limits of one arm, per joint / body (the defaults: a scaled iiwa 7).

    Raises:
        ValueError: naming a bad entry (a mass or torque limit <= 0, an inertia that is not positive definite, a
            negative friction, a wrong shape).
    """

    masses: tuple[float, ...] = DEFAULT_MASSES
    """Mass of body k = 1..7 (kg, > 0). Shape: (7,)."""
    coms: tuple[tuple[float, float, float], ...] = DEFAULT_COMS
    """Centre of mass of body k in DH frame k (m). Shape: (7, 3)."""
    inertias: tuple[tuple[tuple[float, ...], ...], ...] = DEFAULT_INERTIAS
    """Inertia of body k about its COM, axes of DH frame k (kg m², symmetric positive definite). Shape: (7, 3, 3)."""
    viscous: tuple[float, ...] = DEFAULT_VISCOUS
    """Viscous friction of joint k (N m s/rad, >= 0). Shape: (7,)."""
    coulomb: tuple[float, ...] = DEFAULT_COULOMB
    """Coulomb friction of joint k (N m, >= 0). Shape: (7,)."""
    coulomb_speed: float = COULOMB_SPEED
    """Smoothing speed of the Coulomb friction, ``f_c tanh(q̇ / coulomb_speed)`` (rad/s, > 0)."""
    torque_limits: tuple[float, ...] = DEFAULT_TORQUE_LIMITS
    """Largest torque of joint k's drive (N m, > 0). Shape: (7,)."""
    gravity: float = GRAVITY
    """Gravitational acceleration along the world's −z (m/s², >= 0)."""

    def __post_init__(self) -> None:
        n = NUM_JOINTS
        for name in ("masses", "torque_limits"):
            arr = _array(name, getattr(self, name), (n,))
            for k, value in enumerate(arr):
                if value <= 0.0:
                    unit = "kg" if name == "masses" else "N m"
                    raise ValueError(f"{name}[{k}] must be > 0 {unit}, got {float(value)!r}")
        for name in ("viscous", "coulomb"):
            arr = _array(name, getattr(self, name), (n,))
            if (arr < 0.0).any():
                raise ValueError(f"{name} must be >= 0 (friction opposes motion), got {arr.tolist()}")
        _array("coms", self.coms, (n, 3))
        for k, inertia in enumerate(_array("inertias", self.inertias, (n, 3, 3))):
            _check_inertia(k, inertia)
        for name, low, strict in (("coulomb_speed", 0.0, True), ("gravity", 0.0, False)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value < low or (strict and value == low):
                raise ValueError(f"{name} must be a finite number {'>' if strict else '>='} {low}, got {value!r}")

    def array(self, name: str) -> np.ndarray:
        """One field as a float64 array (e.g. ``config.array("torque_limits")``, shape (7,))."""
        return np.asarray(getattr(self, name), dtype=np.float64)


def friction_torque(qd: Array, config: DynamicsConfig) -> Array:
    """Joint friction ``f_v q̇ + f_c tanh(q̇ / v_c)`` (numpy or torch).

    Args:
        qd: Joint velocities (rad/s). Shape: (..., 7).
        config: The friction coefficients.

    Returns:
        The torque the drives spend on friction (N m, the sign of ``q̇``). Shape: (..., 7).
    """
    xp = namespace(qd)
    viscous, coulomb = as_like(config.viscous, qd), as_like(config.coulomb, qd)
    return viscous * qd + coulomb * xp.tanh(qd / config.coulomb_speed)


def finite_differences(q: Array, dt: float, qd0: Array | None = None) -> tuple[Array, Array]:
    """Joint velocities over each env step and accelerations between steps (numpy or torch).

    ``q̇_t = (q_t − q_{t−1}) / dt`` (the env's joint velocity) and ``q̈_t = (q̇_t − q̇_{t−1}) / dt`` for t = 1..T.

    Args:
        q: The joints at steps 0..T (rad). Shape: (T + 1, ..., 7).
        dt: The env's step (s).
        qd0: The velocity before step 1 (zeros when None: an episode starts at rest). Shape: (..., 7).

    Returns:
        ``(q̇, q̈)``, each of shape (T, ..., 7).
    """
    xp = namespace(q)
    qd = (q[1:] - q[:-1]) / dt
    before = xp.zeros_like(qd[:1]) if qd0 is None else qd0[None]
    return qd, (qd - xp.concatenate([before, qd[:-1]])) / dt


def step_torques(dynamics: DualArmDynamics | Any, q_before: Array, qd_before: Array, qd: Array, dt: float) -> Array:
    """The drive torques that give one env step, the scheme of :meth:`DualArmDynamics.trajectory_torques`:
    ``τ = M(q_{t−1}) q̈ + h(q_{t−1}, q̇_{t−1}) + f(q̇_t)`` with ``q̈ = (q̇_t − q̇_{t−1}) / dt``.

    Args:
        dynamics: :class:`DualArmDynamics` (numpy) or :class:`~marl_arms.robot.torch_dynamics.TorchDualArmDynamics`.
        q_before: The joints before the step (rad). Shape: (..., 2, 7).
        qd_before: The velocity over the step before (rad/s; zeros at an episode's first step). Shape: (..., 2, 7).
        qd: The velocity over this step, ``Δq / dt`` (rad/s). Shape: (..., 2, 7).
        dt: The env's step (s).

    Returns:
        Torques (N m). Shape: (..., 2, 7).
    """
    return dynamics.joint_torques(q_before, qd_before, (qd - qd_before) / dt, qd)


def step_costs(torque: Array, qd: Array, limits: Array, dt: float) -> tuple[Array, Array, Array]:
    """What one step costs each arm's drives: the per-step terms of :mod:`marl_arms.evaluation.effort`.

    Args:
        torque: Drive torques of the step (N m). Shape: (..., 2, 7).
        qd: Joint velocities over the step (rad/s). Shape: (..., 2, 7).
        limits: Torque limits (N m). Shape: (7,).
        dt: The env's step (s).

    Returns:
        ``(energy Σ|τ q̇| dt (J), effort Σ τ² dt (N² m² s), peak share max |τ| / τ_max)``, each of shape (..., 2).
    """
    share = abs(torque) / as_like(limits, torque)
    return abs(torque * qd).sum(-1) * dt, (torque * torque).sum(-1) * dt, namespace(share).amax(share, -1)


def _se3(rotation: np.ndarray, translation: np.ndarray) -> pin.SE3:
    return pin.SE3(np.ascontiguousarray(rotation), np.ascontiguousarray(translation, dtype=np.float64))


def _rot_z(angle: float) -> pin.SE3:
    c, s = math.cos(angle), math.sin(angle)
    return _se3(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3))


def _link(k: int) -> pin.SE3:
    """``T_z(d_k) T_x(a_k) R_x(α_k)``: DH frame k in joint k's frame (the part of Table 1's transform after θ)."""
    ca, sa = _rounded(math.cos(DH_ALPHA[k])), _rounded(math.sin(DH_ALPHA[k]))
    rotation = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    return _se3(rotation, np.array([DH_A[k], 0.0, DH_D[k]]))


def build_model(config: DynamicsConfig | None = None, base_pose: np.ndarray | None = None) -> pin.Model:
    """The Pinocchio model of one arm: joint k turns about ``z_{k-1}``, body k carries DH frame k.

    Args:
        config: Inertia, friction and limits (the defaults when None).
        base_pose: The arm's base pose in the world (identity when None). Shape: (4, 4).

    Returns:
        A model with 7 revolute joints ``joint_1..7`` (``q = 0`` is Table 1's θ offsets), operational frames
        ``frame_0..frame_7`` (Table 1's DH frames; ``frame_7`` = ``end_effector``), the config's torque limits and
        friction in ``upperEffortLimit``, ``damping`` and ``upperDryFrictionLimit``, and gravity along −z.
    """
    config = config or DynamicsConfig()
    model = pin.Model()
    model.name = "table1_arm"
    model.gravity = pin.Motion(np.array([0.0, 0.0, -config.gravity, 0.0, 0.0, 0.0]))
    base = pin.SE3.Identity() if base_pose is None else _se3(base_pose[:3, :3], base_pose[:3, 3])
    model.addFrame(pin.Frame("frame_0", 0, base, pin.FrameType.OP_FRAME))
    one = lambda x: np.array([float(x)])  # noqa: E731 - one joint's bound
    parent, placement = 0, base
    for k in range(NUM_JOINTS):
        limit, fc = config.torque_limits[k], config.coulomb[k]
        joint = model.addJoint(parent, pin.JointModelRZ(), placement * _rot_z(DH_THETA_OFFSET[k]), f"joint_{k + 1}",
                               one(-limit), one(limit), one(-np.inf), one(np.inf), one(JOINT_LOWER[k]),
                               one(JOINT_UPPER[k]), one(-fc), one(fc), one(config.viscous[k]))
        inertia = pin.Inertia(config.masses[k], np.asarray(config.coms[k]), np.asarray(config.inertias[k]))
        model.appendBodyToJoint(joint, inertia, _link(k))
        model.addFrame(pin.Frame(f"frame_{k + 1}", joint, _link(k), pin.FrameType.OP_FRAME))
        parent, placement = joint, _link(k)
    model.addFrame(pin.Frame("end_effector", parent, _link(NUM_JOINTS - 1), pin.FrameType.OP_FRAME))
    return model


class DualArmDynamics:
    """Inverse dynamics of both arms with Pinocchio (the referee of :mod:`marl_arms.robot.torch_dynamics`).

    Args:
        base_poses: Each arm's base pose in the world (``EnvConfig.resolved_base_poses()``). Shape: (2, 4, 4).
        config: Inertia, friction and limits of each arm (the defaults when None).
    """

    def __init__(self, base_poses: np.ndarray, config: DynamicsConfig | None = None) -> None:
        self.config = config or DynamicsConfig()
        self.models = [build_model(self.config, pose) for pose in np.asarray(base_poses, dtype=np.float64)]
        self._datas = [m.createData() for m in self.models]

    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Rigid-body joint torques ``M(q) q̈ + C(q, q̇) q̇ + g(q)`` (RNEA, gravity included, no friction).

        Args:
            q: Joints (rad). Shape: (..., 2, 7).
            qd: Joint velocities (rad/s). Shape: (..., 2, 7).
            qdd: Joint accelerations (rad/s²). Shape: (..., 2, 7).

        Returns:
            Joint torques (N m). Shape: (..., 2, 7).
        """
        q, qd, qdd = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (q, qd, qdd)))
        flat = [x.reshape(-1, 2, NUM_JOINTS) for x in (q, qd, qdd)]
        tau = np.empty_like(flat[0])
        for i in range(len(tau)):
            for arm, (model, data) in enumerate(zip(self.models, self._datas)):
                tau[i, arm] = pin.rnea(model, data, flat[0][i, arm], flat[1][i, arm], flat[2][i, arm])
        return tau.reshape(q.shape)

    def gravity_torques(self, q: np.ndarray) -> np.ndarray:
        """The torques that hold the arms still at ``q`` (N m). Shapes: (..., 2, 7) in and out."""
        zeros = np.zeros_like(np.asarray(q, dtype=np.float64))
        return self.rnea(q, zeros, zeros)

    def joint_torques(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, qd_friction: np.ndarray | None = None
                      ) -> np.ndarray:
        """The drives' torques: :meth:`rnea` plus the joint friction at ``qd_friction`` (``qd`` when None).

        Shapes: (..., 2, 7) in and out (N m).
        """
        return self.rnea(q, qd, qdd) + friction_torque(qd if qd_friction is None else qd_friction, self.config)

    def trajectory_torques(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Velocities, accelerations and drive torques of an executed joint trajectory (the scheme of the module's
        docstring: ``τ_t = M(q_{t−1}) q̈_t + h(q_{t−1}, q̇_{t−1}) + f(q̇_t)``).

        Args:
            q: The env's joints at steps 0..T, the episode starting at rest (rad). Shape: (T + 1, 2, 7).
            dt: The env's step (s).

        Returns:
            ``(q̇, q̈, τ)``, each of shape (T, 2, 7) (rad/s, rad/s², N m).
        """
        q = np.asarray(q, dtype=np.float64)
        qd, qdd = finite_differences(q, dt)
        before = np.concatenate([np.zeros_like(qd[:1]), qd[:-1]])
        return qd, qdd, self.joint_torques(q[:-1], before, qdd, qd)
