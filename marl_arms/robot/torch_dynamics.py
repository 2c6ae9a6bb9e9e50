"""Inverse dynamics of both arms batched in torch: the recursive Newton-Euler algorithm on Table 1's DH chain.

The twin of :class:`marl_arms.robot.dynamics.DualArmDynamics` (Pinocchio) for the batched env and the batched
evaluation: float64 or float32, any device, equal to Pinocchio to 1e-9 in float64 (``tests/robot/
test_torch_dynamics.py``). Everything is expressed in the moving DH frames, where a joint's axis
``ζ_k = (0, sin α_k, cos α_k)``, its lever ``r_k = (a_k, d_k sin α_k, d_k cos α_k)`` (origin ``k − 1`` → origin ``k``)
and the body's COM and inertia are constants; only the rotation ``R_k = R_z(θ_k) R_x(α_k)`` changes with ``q``.
Gravity enters as an upward acceleration of the base, expressed in each arm's base frame.

Like :mod:`marl_arms.robot.torch_fk`, a vector is three separate tensors and the constants are Python floats, so the
many exact zeros of Table 1's chain (right angles, one-axis levers, diagonal inertias) drop out of the arithmetic:
the whole recursion is a few hundred elementwise operations on batch-sized tensors.
"""

from __future__ import annotations

import numpy as np
import torch

from marl_arms.robot.dynamics import DynamicsConfig, joint_axes, link_levers
from marl_arms.robot.kinematics import DH_THETA_OFFSET, NUM_JOINTS

_THETA_OFFSET = [float(v) for v in DH_THETA_OFFSET]
"""Table 1's θ offsets as Python floats: a compiled step traces them as constants (a numpy array would not)."""
Scalar = torch.Tensor | float
"""A vector component: a tensor, or a constant (0.0 drops out)."""
Vector = tuple[Scalar, Scalar, Scalar]


def base_gravity(base_poses: np.ndarray, gravity: float) -> np.ndarray:
    """The world's gravity ``(0, 0, −g)`` in each arm's base frame, ``R_baseᵀ g``.

    Args:
        base_poses: Base poses in the world. Shape: (..., 4, 4).
        gravity: ``g`` (m/s²).

    Returns:
        Shape: (..., 3).
    """
    rotation = np.asarray(base_poses, dtype=np.float64)[..., :3, :3]
    return -gravity * rotation[..., 2, :]  # Rᵀ (0, 0, −g) = −g (row 2 of R)


def _is_zero(x: Scalar) -> bool:
    return isinstance(x, float) and x == 0.0


def _mul(a: Scalar, b: Scalar) -> Scalar:
    """``a b``, skipping a zero or unit constant."""
    if _is_zero(a) or _is_zero(b):
        return 0.0
    if isinstance(a, float) and a == 1.0:
        return b
    if isinstance(b, float) and b == 1.0:
        return a
    return a * b


def _add(*terms: Scalar) -> Scalar:
    """The sum of the terms that are not a zero constant."""
    kept = [t for t in terms if not _is_zero(t)]
    if not kept:
        return 0.0
    total = kept[0]
    for t in kept[1:]:
        total = total + t
    return total


def _sub(a: Scalar, b: Scalar) -> Scalar:
    """``a − b``, skipping zero constants."""
    if _is_zero(b):
        return a
    if _is_zero(a):
        return _mul(-1.0, b)
    return a - b


def _plus(u: Vector, v: Vector) -> Vector:
    return (_add(u[0], v[0]), _add(u[1], v[1]), _add(u[2], v[2]))


def _scale(a: Scalar, v: Vector) -> Vector:
    return (_mul(a, v[0]), _mul(a, v[1]), _mul(a, v[2]))


def _cross(u: Vector, v: Vector) -> Vector:
    return (_sub(_mul(u[1], v[2]), _mul(u[2], v[1])), _sub(_mul(u[2], v[0]), _mul(u[0], v[2])),
            _sub(_mul(u[0], v[1]), _mul(u[1], v[0])))


def _dot(u: Vector, v: Vector) -> Scalar:
    return _add(_mul(u[0], v[0]), _mul(u[1], v[1]), _mul(u[2], v[2]))


def _matvec(m: tuple[Vector, Vector, Vector], v: Vector) -> Vector:
    return (_dot(m[0], v), _dot(m[1], v), _dot(m[2], v))


def _constant(x: np.ndarray) -> tuple:
    """An array of constants as nested tuples of Python floats."""
    return tuple(_constant(row) for row in x) if np.ndim(x) else float(x)


class TorchRNEA:
    """RNEA of one arm for a batch of states, in the arm's base frame.

    Args:
        config: Inertia of the bodies (friction is :meth:`TorchDualArmDynamics.joint_torques`'s).
    """

    def __init__(self, config: DynamicsConfig) -> None:
        self.mass = _constant(config.array("masses"))  # (7,)
        self.com = _constant(config.array("coms"))  # (7, 3)
        self.inertia = _constant(config.array("inertias"))  # (7, 3, 3)
        self.axis = _constant(joint_axes())  # ζ_k: (7, 3)
        self.lever = _constant(link_levers())  # r_k: (7, 3)
        self.com_from_joint = _constant(link_levers() + config.array("coms"))  # origin k − 1 → COM k: (7, 3)

    def _to_child(self, k: int, c: torch.Tensor, s: torch.Tensor, v: Vector) -> Vector:
        """``R_kᵀ v``: a vector of frame k − 1 in frame k (``c, s``: cos/sin θ_k)."""
        sa, ca = self.axis[k][1], self.axis[k][2]
        u, w = _add(_mul(c, v[0]), _mul(s, v[1])), _sub(_mul(c, v[1]), _mul(s, v[0]))  # R_z(θ)ᵀ
        return (u, _add(_mul(ca, w), _mul(sa, v[2])), _sub(_mul(ca, v[2]), _mul(sa, w)))  # R_x(α)ᵀ

    def _to_parent(self, k: int, c: torch.Tensor, s: torch.Tensor, v: Vector) -> Vector:
        """``R_k v``: a vector of frame k in frame k − 1."""
        sa, ca = self.axis[k][1], self.axis[k][2]
        y, z = _sub(_mul(ca, v[1]), _mul(sa, v[2])), _add(_mul(sa, v[1]), _mul(ca, v[2]))  # R_x(α)
        return (_sub(_mul(c, v[0]), _mul(s, y)), _add(_mul(s, v[0]), _mul(c, y)), z)  # R_z(θ)

    def __call__(self, q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor, gravity: torch.Tensor) -> torch.Tensor:
        """Rigid-body joint torques ``M(q) q̈ + C(q, q̇) q̇ + g(q)``.

        Args:
            q: Joints (rad). Shape: (..., 7).
            qd: Joint velocities (rad/s). Shape: (..., 7).
            qdd: Joint accelerations (rad/s²). Shape: (..., 7).
            gravity: Gravity's acceleration in the base frame (:func:`base_gravity`). Shape: broadcastable to (..., 3).

        Returns:
            Joint torques (N m). Shape: (..., 7).
        """
        cos, sin = self.angles(q)
        gravity = gravity.to(q.dtype).movedim(-1, 0)
        return self.rows(cos, sin, list(qd.movedim(-1, 0).contiguous()), list(qdd.movedim(-1, 0).contiguous()),
                         (gravity[0], gravity[1], gravity[2]), q)

    @staticmethod
    def angles(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``cos θ_k, sin θ_k`` of Table 1's joint angles ``θ = q + offset``, joint first: shapes (7, ...)."""
        theta = (q + torch.tensor(_THETA_OFFSET, dtype=q.dtype, device=q.device)).movedim(-1, 0).contiguous()
        return theta.cos(), theta.sin()  # each row contiguous

    def rows(self, cos: torch.Tensor, sin: torch.Tensor, qd: list[Scalar], qdd: list[Scalar], gravity: Vector,
             like: torch.Tensor) -> torch.Tensor:
        """RNEA on joint-first rows, any of which may be a constant (``0.0`` drops out of the arithmetic: the mass
        matrix's columns are RNEAs with constant unit accelerations, no velocity and no gravity).

        Args:
            cos, sin: :meth:`angles`. Shapes: (7, ...).
            qd: Joint velocities per joint (rad/s): 7 tensors of shape (...) or floats.
            qdd: Joint accelerations per joint (rad/s²): the same.
            gravity: Gravity's acceleration in the base frame, per axis: tensors or floats.
            like: Shapes the result: (..., 7).

        Returns:
            Joint torques (N m). Shape: (..., 7).
        """
        omega, alpha, accel = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), _scale(-1.0, gravity)
        forces, moments = [], []
        for k in range(NUM_JOINTS):  # outwards: velocities and accelerations of body k in frame k
            c, s, z = cos[k], sin[k], self.axis[k]
            inherited, spin = self._to_child(k, c, s, omega), _scale(qd[k], z)
            omega = _plus(inherited, spin)
            alpha = _plus(_plus(self._to_child(k, c, s, alpha), _scale(qdd[k], z)), _cross(inherited, spin))
            accel = self._to_child(k, c, s, accel)
            r, p = self.lever[k], self.com[k]
            accel = _plus(accel, _plus(_cross(alpha, r), _cross(omega, _cross(omega, r))))
            accel_com = _plus(accel, _plus(_cross(alpha, p), _cross(omega, _cross(omega, p))))
            inertia = self.inertia[k]
            forces.append(_scale(self.mass[k], accel_com))
            moments.append(_plus(_matvec(inertia, alpha), _cross(omega, _matvec(inertia, omega))))
        return self._inwards(cos, sin, forces, moments, like)

    def mass_matrix(self, q: torch.Tensor) -> torch.Tensor:
        """The joint-space mass matrix ``M(q)``, column ``j`` the RNEA of a unit acceleration of joint ``j`` with no
        velocity and no gravity (bodies before ``j`` drop out). Shapes: (..., 7) in, (..., 7, 7) out (kg m²)."""
        cos, sin = self.angles(q)
        zero = [0.0] * NUM_JOINTS
        columns = [self.rows(cos, sin, zero, [float(i == j) for i in range(NUM_JOINTS)], (0.0, 0.0, 0.0), q)
                   for j in range(NUM_JOINTS)]
        return torch.stack(columns, -1)

    def _inwards(self, cos: torch.Tensor, sin: torch.Tensor, forces: list[Vector], moments: list[Vector],
                 like: torch.Tensor) -> torch.Tensor:
        """The backward pass: each body's force and its moment about joint k's origin, projected on joint k's axis."""
        tau: list[Scalar] = [0.0] * NUM_JOINTS
        force, moment = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        for k in range(NUM_JOINTS - 1, -1, -1):
            child_force, child_moment = force, moment
            if k < NUM_JOINTS - 1:
                c, s = cos[k + 1], sin[k + 1]
                child_force, child_moment = self._to_parent(k + 1, c, s, force), self._to_parent(k + 1, c, s, moment)
            force = _plus(forces[k], child_force)
            moment = _plus(_plus(moments[k], child_moment),
                           _plus(_cross(self.lever[k], child_force), _cross(self.com_from_joint[k], forces[k])))
            tau[k] = _dot(moment, self.axis[k])
        shape = like.shape
        return torch.stack([t.expand(shape[:-1]) if isinstance(t, torch.Tensor) else like.new_full(shape[:-1], t)
                            for t in tau], -1)


class TorchDualArmDynamics:
    """Inverse dynamics of both arms, batched: :class:`marl_arms.robot.dynamics.DualArmDynamics` in torch.

    Args:
        base_poses: Each arm's base pose in the world. Shape: (2, 4, 4).
        config: Inertia, friction and limits of each arm (the defaults when None).
        dtype: Floating dtype of the results.
        device: Torch device.
    """

    def __init__(self, base_poses: np.ndarray, config: DynamicsConfig | None = None,
                 dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu") -> None:
        self.config = config or DynamicsConfig()
        self._rnea = TorchRNEA(self.config)
        self.gravity = torch.as_tensor(base_gravity(base_poses, self.config.gravity), dtype=dtype, device=device)
        self.torque_limits = torch.as_tensor(self.config.array("torque_limits"), dtype=dtype, device=device)
        # friction coefficients as Python floats: a compiled step traces them as constants (an array would not)
        self._viscous = [float(v) for v in np.broadcast_to(self.config.array("viscous"), (NUM_JOINTS,))]
        self._coulomb = [float(v) for v in np.broadcast_to(self.config.array("coulomb"), (NUM_JOINTS,))]

    def rnea(self, q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor) -> torch.Tensor:
        """Rigid-body joint torques (gravity included, no friction). Shapes: (..., 2, 7) in and out (N m)."""
        return self._rnea(q, qd, qdd, self.gravity)

    def mass_matrix(self, q: torch.Tensor) -> torch.Tensor:
        """Each arm's mass matrix ``M(q)``. Shapes: (..., 2, 7) in, (..., 2, 7, 7) out (kg m²)."""
        return self._rnea.mass_matrix(q)

    def bias(self, q: torch.Tensor, qd: torch.Tensor) -> torch.Tensor:
        """``h(q, q̇) = C(q, q̇) q̇ + g(q)``, the RNEA with no acceleration. Shapes: (..., 2, 7) in and out (N m)."""
        cos, sin = self._rnea.angles(q)
        gravity = self.gravity.to(q.dtype)
        return self._rnea.rows(cos, sin, list(qd.movedim(-1, 0).contiguous()), [0.0] * NUM_JOINTS,
                               (gravity[:, 0], gravity[:, 1], gravity[:, 2]), q)

    def joint_torques(self, q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor,
                      qd_friction: torch.Tensor | None = None) -> torch.Tensor:
        """The drives' torques: :meth:`rnea` plus the joint friction at ``qd_friction`` (``qd`` when None).

        Shapes: (..., 2, 7) in and out (N m).
        """
        v = qd if qd_friction is None else qd_friction
        viscous, coulomb = (torch.tensor(c, dtype=v.dtype, device=v.device) for c in (self._viscous, self._coulomb))
        return self.rnea(q, qd, qdd) + viscous * v + coulomb * torch.tanh(v / self.config.coulomb_speed)
