"""Configuration of the dual-arm environment.

:class:`EnvConfig` maps one-to-one onto a train config's ``env`` section (``docs/configuration.md``);
:meth:`EnvConfig.from_dict` rejects unknown keys, wrong types and out-of-range values with an error naming the key, the
value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from marl_arms.envs.obstacle_scenarios import ObstacleScenario
from marl_arms.envs.rewards import OBSTACLE_TERMS, validate_reward_terms
from marl_arms.retired import drop_retired_env
from marl_arms.robot.layout import torso_base_poses

TASKS = ("reach", "cross", "track")
STATIC_TASKS = ("reach", "cross")
"""Tasks with one static target per arm (the others follow a target trajectory)."""
ACTION_MODES = ("delta", "absolute", "task")
TARGETS = ("position", "pose")
DYNAMICS = ("kinematic", "torque")


def default_rewards() -> dict[str, dict[str, float]]:
    """Default reward terms: name -> ``{"weight": w, **params}`` (see :mod:`marl_arms.envs.rewards`)."""
    return {
        "position_error_l2": {"weight": -1.0},
        "position_error_tanh": {"weight": 1.0, "std": 0.02},
        "position_error_fine_tanh": {"term": "position_error_tanh", "weight": 1.0, "std": 0.002},
        "motion_l1": {"weight": -0.02},
        "collision": {"weight": -10.0},
        "clearance_hinge": {"weight": -20.0, "margin": 0.05},
        "clearance_barrier": {"weight": -100.0, "rate": 0.3},
        "self_collision": {"weight": -5.0},
    }


def obstacle_rewards() -> dict[str, dict[str, float]]:
    """The terms that obstacles add to the reward terms (each arm its own: the arm that touches an obstacle made the
    contact, see docs/obstacles.md)."""
    return {
        "obstacle_collision": {"weight": -10.0},
        "obstacle_clearance_hinge": {"weight": -20.0, "margin": 0.05},
    }


def build_scenario(values: Any) -> ObstacleScenario:
    """An :class:`ObstacleScenario` from a config mapping; raises ``ValueError`` naming an unknown key or bad value."""
    if isinstance(values, ObstacleScenario):
        return values
    if not isinstance(values, dict):
        raise ValueError(f"obstacles must be a mapping of ObstacleScenario fields or null, got {values!r}")
    known = {f.name for f in dataclasses.fields(ObstacleScenario)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"unknown obstacles key(s) {unknown}; allowed keys: {sorted(known)}")
    try:
        scenario = ObstacleScenario(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})
    except ValueError as exc:
        raise ValueError(f"obstacles.{exc}") from exc
    if not scenario.static_kinds and not scenario.moving_kinds:
        raise ValueError("obstacles needs at least one static or moving obstacle (static_kinds, moving_kinds); "
                         "use obstacles: null for none")
    return scenario


def pose_rewards() -> dict[str, dict[str, float]]:
    """The orientation terms that ``target: pose`` adds to the default reward terms."""
    return {
        "orientation_error": {"weight": -0.1},
        "orientation_error_tanh": {"weight": 0.5, "std": 0.2},
        "orientation_error_fine_tanh": {"term": "orientation_error_tanh", "weight": 0.5, "std": 0.02},
    }


@dataclass
class EnvConfig:
    """Every setting of the dual-arm environment (SI units: metres, radians, seconds)."""

    task: str = "reach"
    """``reach`` (one static target per arm), ``cross`` (reach, each target past the shoulders' mid-plane on the
    other arm's side, each start on the own side) or ``track`` (a target trajectory l(t) per arm)."""
    target: str = "position"
    """``position``: each arm's target is a point (the paper's reward); ``pose``: a full end-effector pose ⟨p, φ⟩,
    scored by the position error and the geodesic angle to the target rotation (see the env card)."""
    observe_joint_motion: bool = False
    """Append both arms' joint velocities over the last step, ``(q_t - q_{t-1}) / dt`` (rad/s; 0 at the start of an
    episode), to the observation (own, then the other arm's: 14 slots) and the state (arm 0, arm 1: 14 slots), as
    Isaac Lab's ``joint_vel`` term does. With it the policy can tell an arm that has stopped from one passing
    through the same joint angles. ``False`` keeps the default layout."""
    dynamics_infos: bool = False
    """Report each step's drive torques in the infos (per agent: ``joint_torque`` (7,) N m, ``energy_j``, ``effort``,
    ``peak_torque_share``; the batched env's ``info`` has them batched): inverse dynamics of the executed step
    (:mod:`marl_arms.robot.dynamics`, Pinocchio in the ParallelEnv, its torch twin in the batched env), the
    evaluation's scheme. Off by default: it adds ~15 µs to a ParallelEnv step. A reward term that reads torques
    (``mechanical_energy``, ``effort``) computes them either way."""
    dynamics: str = "kinematic"
    """``kinematic``: each action moves the joints to their next angles within the speed limit; ``torque``: the next
    angles are the targets of the arms' drives, which follow them with joint torques within their limits, integrated
    with the forward dynamics (:mod:`marl_arms.robot.drives`: Pinocchio's ABA in the ParallelEnv, a torch twin in the
    batched env). The joint velocities are then state: it needs ``observe_joint_motion``, which observes the drives'
    velocities; the safety filter (a one-step kinematic projection) refuses it."""
    drive_frequency_hz: float = 4.0
    """``torque``: the drives' natural frequency ω / 2π (Hz)."""
    drive_damping_ratio: float = 1.0
    """``torque``: the drives' damping ratio ζ."""
    drive_substeps: int = 2
    """``torque``: integration substeps per env step (2: 25 ms at the default ``dt``, stable at 4 Hz; 6 Hz is not)."""
    max_steps: int = 100
    """Episode length; the episode is truncated after this many steps."""
    dt: float = 0.05
    """Control period (s)."""
    action_mode: str = "delta"
    """``delta``: q += a * max_joint_speed * dt; ``absolute``: a in [-1, 1] maps linearly onto the joint range;
    ``task``: a = (end-effector twist in the arm's base frame, elbow self-motion), see
    :mod:`marl_arms.control.task_space`."""
    max_joint_speed: float = 1.0
    """Largest joint speed of the ``delta`` and ``task`` actions (rad/s): 0.05 rad per step at the default ``dt``."""
    max_ee_speed: float = 0.5
    """``task`` actions: end-effector speed at a = 1 (m/s): 25 mm per step at the default ``dt``."""
    max_ee_angular_speed: float = 2.0
    """``task`` actions: end-effector angular speed at a = 1 (rad/s)."""
    task_damping: float = 1.0
    """``task`` actions: damping λ of the least-squares map, in units of the scaled twist (dimensionless)."""
    collision_threshold: float = 0.02
    """The paper's D: a collision is a link-surface distance below it (m)."""
    link_radii: tuple[float, float, float] = (0.04, 0.035, 0.03)
    """Capsule radius of the upper arm, forearm and hand (m)."""
    shoulder_separation: float = 0.30
    """Distance between the shoulders of the default torso layout (m)."""
    shoulder_yaw_deg: float = 70.0
    """Inward turn of each shoulder of the default layout about the vertical (deg)."""
    shoulder_height: float = 0.0
    """Height of the shoulders above the world origin in the default layout (m)."""
    base_poses: list | None = None
    """Two 4x4 base poses ``[arm_0, arm_1]`` overriding the default layout (rotation must be proper)."""
    success_threshold: float = 0.01
    """Position error counted as a success in ``infos`` (m)."""
    track_max_amplitude: float = 0.6
    """Largest joint amplitude of a tracking trajectory, as a share of the room to the nearer joint limit."""
    track_speed_fraction: float = 0.5
    """Peak joint speed of a trajectory as a share of ``max_joint_speed``."""
    cost_margin: float = 0.01
    """Safety cost (:mod:`marl_arms.envs.costs`): a step costs when a distance is below D + this margin (m)."""
    cross_margin: float = 0.1
    """Task ``cross``: how far past the shoulders' mid-plane each target lies, and each start on the own side (m)."""
    max_sampling_tries: int = 1000
    """Rejection-sampling budget for collision-free targets and starts."""
    obstacles: dict[str, Any] | None = None
    """Obstacles drawn per episode (tasks ``reach`` and ``cross``): the fields of
    :class:`marl_arms.envs.obstacle_scenarios.ObstacleScenario` (``static_kinds``, ``moving_kinds``,
    ``moving_motions``, ``radius_range``, ``max_speed``, ...; presets in ``configs/obstacles/``). ``None`` (the
    default): no obstacles, and the observation, state, rewards and infos of today exactly. With obstacles and no
    obstacle term named in ``rewards``, the terms of :func:`obstacle_rewards` are added."""
    rewards: dict[str, dict[str, float]] = field(default_factory=default_rewards)
    """Reward terms: name -> ``{"weight": w, **params}``; the sign lives in the weight. With ``target: pose`` and the
    default terms, the orientation terms of :func:`pose_rewards` are added."""

    def __post_init__(self) -> None:
        if self.target == "pose" and self.rewards == default_rewards():
            self.rewards = {**default_rewards(), **pose_rewards()}
        named = {spec.get("term", name) for name, spec in self.rewards.items() if isinstance(spec, dict)} \
            if isinstance(self.rewards, dict) else set()
        if self.obstacles is not None and not named & set(obstacle_rewards()):
            self.rewards = {**self.rewards, **obstacle_rewards()}

    def scenario(self) -> ObstacleScenario | None:
        """The validated obstacle scenario, or None without obstacles."""
        return None if self.obstacles is None else build_scenario(self.obstacles)

    @property
    def num_obstacles(self) -> int:
        """Obstacle slots per episode (static, then moving); 0 without obstacles."""
        scenario = self.scenario()
        return 0 if scenario is None else len(scenario.static_kinds) + len(scenario.moving_kinds)

    @classmethod
    def from_dict(cls, values: dict[str, Any] | None) -> EnvConfig:
        """Builds a validated config; unknown keys are errors, retired keys (:mod:`marl_arms.retired`) are accepted
        at their off-value only."""
        values = drop_retired_env(dict(values or {}))
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown env config key(s) {unknown}; allowed keys: {sorted(known)}")
        config = cls(**values)
        config.validate()
        return config

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (YAML-serialisable)."""
        out = dataclasses.asdict(self)
        out["link_radii"] = list(self.link_radii)
        return out

    def validate(self) -> None:
        """Raises ``ValueError`` naming the first bad value."""
        _choice("task", self.task, TASKS)
        _choice("action_mode", self.action_mode, ACTION_MODES)
        _choice("target", self.target, TARGETS)
        _choice("dynamics", self.dynamics, DYNAMICS)
        _number("drive_frequency_hz", self.drive_frequency_hz, low=0.0, strict=True)
        _number("drive_damping_ratio", self.drive_damping_ratio, low=0.0, strict=True)
        _integer("drive_substeps", self.drive_substeps, 1)
        self.observe_joint_motion = _flag("observe_joint_motion", self.observe_joint_motion)
        self.dynamics_infos = _flag("dynamics_infos", self.dynamics_infos)
        if self.dynamics == "torque" and not self.observe_joint_motion:
            raise ValueError("dynamics 'torque' makes the joint velocities state: set observe_joint_motion: true "
                             "(got false)")
        _integer("max_steps", self.max_steps, 1)
        _integer("max_sampling_tries", self.max_sampling_tries, 1)
        for name in ("dt", "max_joint_speed", "max_ee_speed", "max_ee_angular_speed", "task_damping",
                     "success_threshold", "track_speed_fraction", "shoulder_separation"):
            _number(name, getattr(self, name), low=0.0, strict=True)
        _number("collision_threshold", self.collision_threshold, low=0.0)
        _number("shoulder_yaw_deg", self.shoulder_yaw_deg)
        _number("shoulder_height", self.shoulder_height)
        _number("cross_margin", self.cross_margin, low=0.0)
        _number("cost_margin", self.cost_margin, low=0.0)
        _number("track_max_amplitude", self.track_max_amplitude, low=0.0, strict=True)
        if self.track_max_amplitude > 1.0:
            raise ValueError(f"track_max_amplitude must be in (0, 1], got {self.track_max_amplitude!r}")
        radii = _sequence("link_radii", self.link_radii, 3)
        for r in radii:
            _number("link_radii", r, low=0.0, strict=True)
        self.link_radii = tuple(float(r) for r in radii)
        if self.base_poses is not None:
            self.base_poses = validate_base_poses(self.base_poses).tolist()
        validate_reward_terms(self.rewards)
        if self.obstacles is not None:
            if self.task not in STATIC_TASKS:
                raise ValueError(f"obstacles are drawn near the straight paths of the static tasks "
                                 f"{list(STATIC_TASKS)}; task {self.task!r} has none (set obstacles: null)")
            self.obstacles = {k: list(v) if isinstance(v, tuple) else v
                              for k, v in dataclasses.asdict(build_scenario(self.obstacles)).items()}
        _check_obstacle_terms(self.rewards, self.obstacles is not None)

    def resolved_base_poses(self) -> np.ndarray:
        """The two base poses in use. Shape: (2, 4, 4)."""
        if self.base_poses is not None:
            return np.asarray(self.base_poses, dtype=np.float64)
        return torso_base_poses(self.shoulder_separation, self.shoulder_yaw_deg, self.shoulder_height)


def validate_base_poses(poses: Any) -> np.ndarray:
    """Checks two homogeneous 4x4 poses with proper rotations. Returns them as shape (2, 4, 4)."""
    try:
        arr = np.asarray(poses, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"base_poses must be two 4x4 numeric matrices, got {poses!r}") from exc
    if arr.shape != (2, 4, 4):
        raise ValueError(f"base_poses must have shape (2, 4, 4) (one 4x4 pose per arm), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("base_poses must be finite, got a NaN or inf entry")
    for k, pose in enumerate(arr):
        rot = pose[:3, :3]
        if not np.allclose(pose[3], [0, 0, 0, 1]):
            raise ValueError(f"base_poses[{k}] last row must be [0, 0, 0, 1], got {pose[3].tolist()}")
        if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
            raise ValueError(
                f"base_poses[{k}] rotation must be proper (orthonormal, det +1), got det {np.linalg.det(rot):.4f}"
            )
    return arr


def _check_obstacle_terms(rewards: dict, obstacles: bool) -> None:
    """Raises ``ValueError`` naming an obstacle reward term configured without obstacles."""
    if obstacles:
        return
    for name, spec in rewards.items():
        if spec.get("term", name) in OBSTACLE_TERMS:
            raise ValueError(f"rewards.{name} reads the obstacles' clearance, but the env has no obstacles "
                             f"(set env.obstacles, or drop the term)")


def _choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be true or false, got {value!r}")
    return bool(value)


def _integer(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


def _number(name: str, value: Any, low: float | None = None, strict: bool = False) -> None:
    """Checks a finite real number, optionally ``> low`` (strict) or ``>= low``."""
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    ok = ok and math.isfinite(value)
    if ok and low is not None:
        ok = value > low if strict else value >= low
    if not ok:
        bound = "" if low is None else f" {'>' if strict else '>='} {low}"
        raise ValueError(f"{name} must be a finite number{bound}, got {value!r}")


def _sequence(name: str, value: Any, length: int) -> list:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != length:
        raise ValueError(f"{name} must be a sequence of {length} numbers, got {value!r}")
    return list(value)
