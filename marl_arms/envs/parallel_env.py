"""Dual-arm cooperative reaching and tracking: a PettingZoo ParallelEnv, one agent per 7-DOF arm.

=================  ==========================================================================================
Import             ``from marl_arms import parallel_env, env, raw_env``
Agents             ``arm_0`` (right shoulder), ``arm_1`` (left shoulder)
Action (each)      ``Box(-1, 1, (7,), float32)``
Observation        ``Box((38,), float64)``; +6 with ``target="pose"``, +14 with ``observe_joint_motion=True``,
                   +14 per obstacle
State              ``Box((37,), float64)``; +6 with ``target="pose"``, +14 with ``observe_joint_motion=True``,
                   +10 per obstacle +2
=================  ==========================================================================================

Two arms with Table 1's kinematics sit on a torso whose shoulders are 0.30 m apart and turned 70° inward, so their
work areas intersect. Each agent steers its arm towards its target (``reach``: a static point; ``cross``: a static
point on the other arm's side, so the arms must pass each other; ``track``: a point of the trajectory l(t), the
paper's ``s_t = <q_t, l_{t+1}>``), and both share a penalty when the arms come closer than D, measured with coal on
link capsules.

**Action.** ``delta`` mode (default): ``q_{t+1} = q_t + a · max_joint_speed · dt``; ``absolute`` mode (the paper's
``a_t ≡ q_{t+1}``): ``a ∈ [-1, 1]`` maps linearly onto Table 1's range. Finite actions outside [-1, 1] are clipped
to it; the result is clipped to the joint limits and ``infos[agent]["joints_clipped"]`` counts the clipped joints.
NaN/inf, a wrong shape or a non-float dtype raise ``ValueError`` and leave the env unchanged.

``task`` mode (task-space control, :mod:`marl_arms.control.task_space`): the same 7-D box read, in the arm's own base
frame, as the end effector's linear velocity ``a[0:3] · max_ee_speed`` (0.5 m/s: 25 mm per step), its angular
velocity ``a[3:6] · max_ee_angular_speed`` (2 rad/s) and the elbow's self-motion ``a[6]`` (joint 3's step projected
into the Jacobian's null space, ``· max_joint_speed · dt``). Damped least squares on the analytic Jacobian
(``task_damping``) turns it into a joint step; where a joint would
exceed ``max_joint_speed`` the whole step is scaled down (direction kept); then the joint limits clip as in ``delta``
mode. With position targets the angular part is free for the policy to use (the hand's orientation is not scored).

``dynamics="torque"`` (default ``kinematic``): that next ``q`` is the target of each arm's drives, which follow it with
torques within their limits (computed torque on a reference ramped at most at ``max_joint_speed``), integrated with
Pinocchio's ABA over ``drive_substeps`` (:mod:`marl_arms.robot.drives`, docs/dynamics.md); the joint-motion slots then
hold the drives' velocities. The safety filter refuses this mode (it projects one kinematic step).

**Targets.** ``target="position"`` (default): each arm's target is a point. ``target="pose"``: a full pose
⟨p, φ⟩ (FK of the same collision-free target configurations), scored by the position error and the **geodesic
angle** between the hand's rotation R and the target's R_t, ``θ = |log(R_t Rᵀ)|`` in [0, π] (through the unit
quaternion: no Euler wrap-around or gimbal lock; :mod:`marl_arms.robot.orientation`). It appends six observation slots
and six state slots (below) and the reward terms ``orientation_error`` (θ, Isaac Lab's ``orientation_command_error``)
and ``orientation_error_tanh`` (coarse, std 0.2 rad, and fine, std 0.02 rad) to the default terms.

**Observation of agent i** (j is the other arm; metres, radians). Points and directions are expressed in arm i's
own base frame (Table 1's frame 0: ``p_i = R_i^T (p - t_i)`` with ``(R_i, t_i)`` the base pose, see
:mod:`marl_arms.robot.layout`), so that reaching looks the same to both arms and one shared actor serves both; the
global state keeps the world frame (x forward, y left, z up):

=======  ==================================  =====  ===================
index    meaning                             unit   range
=======  ==================================  =====  ===================
0-6      own joint angles q_i                rad    Table 1's ranges
7-13     other arm's joint angles q_j        rad    Table 1's ranges
14-16    own target l_i(t+1) position        m      [-2, 2]
17-19    other arm's target position         m      [-2, 2]
20-22    own end-effector position           m      [-2, 2]
23-25    own error: target - end effector    m      [-2, 2]
26-28    other arm's end-effector position   m      [-2, 2]
29       clearance (signed, inter-arm)       m      [-1, 3]
30       share of the episode left           1      [0, 1]
31-33    separation direction: unit vector   1      [-1, 1]
         from the own arm's closest link
         point towards the other arm's
34-36    fine error: ``e / max(|e|, 1 cm)``  1      [-1, 1]
         (``e`` = slots 23-25: the error
         magnified within 1 cm)
37       near contact: ``clip((clearance     1      [-1, 1]
         - D) / 2 cm, -1, 1)`` (slot 29
         magnified around D)
38-40    (pose) own rotation error           rad    [-π, π]
         ``log(R_t(t+1) Rᵀ)``, base frame
         (norm: the geodesic angle)
41-43    (pose) ``e / max(|e|, 0.05 rad)``   1      [-1, 1]
next 14  (``observe_joint_motion``) own      rad/s  ±max_joint_speed
         joints' velocities over the last          (``absolute``:
         step ``(q_t - q_{t-1}) / dt``, then       ±range / dt)
         the other arm's (0 after a reset)
next     (``obstacles``) per obstacle, the   m,     ±(2 + max_speed ·
14 × n   nearest to the own arm first: axis  m/s    episode length)
         start (3), axis end (3; a sphere's
         centre twice), radius (1), velocity
         (3; 0 when static), the vector from
         the own arm's nearest link surface
         point to the obstacle's (3) and that
         signed clearance (1); base frame
=======  ==================================  =====  ===================

**State** (``state()``, for a centralised critic): ``q_0, q_1`` (0-13), targets of arm 0 and 1 (14-19), end
effectors (20-25), errors target - end effector (26-31), clearance (32), share of the episode left (33), the
separation direction from arm 0 to arm 1 (34-36; the axis of the closest capsule pair, coal's ``normal``); with
``target="pose"`` the rotation errors of arm 0 and arm 1 in the world frame (37-42); with
``observe_joint_motion=True`` the joint velocities of arm 0 and arm 1 over the last step (the next 14, rad/s); with
``obstacles`` per obstacle slot (static ones first) its axis start, axis end, radius and velocity in the world frame
(10 each), then arm 0's and arm 1's clearance to the obstacles (2).

**Obstacles** (``obstacles``: an :class:`~marl_arms.envs.obstacle_scenarios.ObstacleScenario` mapping; presets in
``configs/obstacles/``; ``reach`` and ``cross``): each episode draws static spheres and capsules near the straight
paths from start to target and moving ones that cross the workspace (passes at constant velocity or periodic paths,
at most ``max_speed``), clear of the start, the target and the shoulders (:mod:`marl_arms.envs.obstacle_scenarios`).
The episode carries them (``Episode.obstacles``, every step's place), so ``reset(options={"episode": ...})`` and the
batched env replay them. An arm touches an obstacle when its clearance (coal, link capsules against the obstacles'
shapes) is below D; each arm pays its own contacts (``obstacle_collision``, ``obstacle_clearance_hinge``: added to
the reward terms when none is named), while the inter-arm penalty stays shared; the safety cost counts both.
``infos[agent]`` gains ``obstacle_clearance`` and ``obstacle_collision``. Without obstacles nothing changes.

**Reward of agent i**: the weighted terms of ``config.rewards`` (:mod:`marl_arms.envs.rewards`): its own position error
(``position_error_l2``, ``position_error_tanh``), its own motion cost ``sum |Δq|`` (``motion_l1``), the *shared*
collision penalty (``collision``, ``clearance_hinge`` near D, ``clearance_barrier`` for closing in on the other arm
fast: both agents get the same value) and its own self-collision. Not in the defaults: ``joint_pos_limits`` (rad
inside ``margin`` of the joint limits, Isaac Lab's term of that name). ``infos[agent]["reward/<term>"]`` holds each
weighted term of the agent's own (:func:`reward_terms` collects them).

**Episode.** Targets and starts are collision-free (inter-arm and self), drawn as in the paper's step 2
(:mod:`marl_arms.envs.tasks`). No termination; truncation after ``max_steps``.

**Task ``cross``.** The mid-plane bisects the two shoulder origins (``y = 0`` in the default layout, normal from
arm 0 towards arm 1). Each arm's target end effector lies at least ``cross_margin`` (0.1 m) past it, on the other
arm's side, and each arm starts with its end effector at least ``cross_margin`` on its own side. Straight joint-space
motion from start to target collides far more often than in ``reach``
(:func:`marl_arms.evaluation.layout_stats.naive_motion_collision_share`, ``python -m benchmarks.bench_env``; the
shares are in docs/environment.md).

**infos[agent]**: ``q`` (rad), ``ee_pos``, ``target_pos`` (world, m), ``target_euler`` (Z-Y-X, rad), ``pos_error``
(m), ``clearance`` (m), ``collision`` (clearance < D), ``self_distance`` (m), ``self_collision``,
``joints_clipped``, ``success`` (pos_error < success_threshold), ``step``, ``cost`` (the shared safety cost of
:mod:`marl_arms.envs.costs`: 1 when a distance is below D + ``cost_margin``), and ``reward/<term>`` per
reward term (flat: every info value is a number or an array, as TorchRL's ``PettingZooWrapper`` needs); with
``target="pose"`` also ``target_rot`` (world rotation matrix) and ``orient_error`` (geodesic angle, rad); with
``dynamics_infos=True`` the step's drive torques ``joint_torque`` (N m), ``energy_j`` (J), ``effort`` (N² m² s) and
``peak_torque_share`` (of the torque limits; inverse dynamics of the executed step, docs/dynamics.md). Reward terms
``mechanical_energy``, ``effort`` and ``in_motion`` price the same (not in the defaults).

**Arguments**: ``parallel_env(config=None, render_mode=None, **overrides)``; ``config`` is an
:class:`~marl_arms.config.EnvConfig` or a dict of its fields, and keyword overrides win.

Version history: v0 — first release; v0.1 — task ``cross`` (``cross_margin``), ``cost_margin`` (the batched env's
safety cost); v0.2 — flat ``reward/<term>`` infos instead of the nested ``reward_terms``, ``action_mode="task"``
(``max_ee_speed``, ``max_ee_angular_speed``, ``task_damping``) and ``target="pose"`` (default layouts unchanged);
v0.3 — ``observe_target_motion`` (opt-in feed-forward slots; default layouts unchanged) and ``cost_shape``;
v0.4 — ``task_limit_gain`` and the team reward terms ``partner_position_error_*`` (opt-in; defaults unchanged);
v0.5 — ``observe_joint_motion`` (opt-in joint-velocity slots; default layouts unchanged);
v1 (``dual_arm_v1``) — the options measured and not adopted retired: ``observe_target_motion``, ``task_limit_gain``,
``cost_shape``, ``local_ratio`` and the ``partner_position_error_*`` terms (a config may still name them at their
off-value, :mod:`marl_arms.retired`); every default observation, state, reward and transition unchanged;
v1.1 — ``obstacles`` (static and moving obstacles, their observation and state slots, rewards, cost and infos),
``dynamics_infos`` and the reward terms ``mechanical_energy``, ``effort``, ``in_motion`` (all opt-in; defaults
unchanged); v1.2 — ``dynamics="torque"`` (``drive_frequency_hz``, ``drive_damping_ratio``, ``drive_substeps``): the
actions' joint targets followed by torque-limited drives integrated with Pinocchio's ABA, the drives' velocities in
the joint-motion slots (opt-in, needs ``observe_joint_motion``; the default transition unchanged).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numba
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from marl_arms.config import EnvConfig
from marl_arms.envs.costs import near_collision_of_step
from marl_arms.envs.simulator import (
    JOINT_MOTION_SLOTS,
    OBS_DIM,
    POSE_SLOTS,
    STATE_DIM,
    DualArmSim,
    Episode,
    joint_motion_slots,
    observation_dim,
    obstacle_slots,
    state_dim,
)
from marl_arms.robot.dynamics import step_costs
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, NUM_JOINTS

AGENTS = ("arm_0", "arm_1")
POS_BOUND = 2.0


REWARD_PREFIX = "reward/"
"""Prefix of the info keys that hold the weighted reward terms."""


def reward_terms(info: dict) -> dict[str, float]:
    """The weighted reward terms of one agent's ``info`` (its ``reward/<term>`` entries) by term name."""
    return {k[len(REWARD_PREFIX):]: v for k, v in info.items() if k.startswith(REWARD_PREFIX)}


def make_config(config: EnvConfig | dict | None, overrides: dict[str, Any]) -> EnvConfig:
    """Merges a config (object or dict) with keyword overrides and validates the result."""
    base = config.to_dict() if isinstance(config, EnvConfig) else dict(config or {})
    return EnvConfig.from_dict({**base, **overrides})


def _observation_bounds(config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    low, high = np.full(observation_dim(config), -POS_BOUND), np.full(observation_dim(config), POS_BOUND)
    low[0:7], high[0:7] = JOINT_LOWER, JOINT_UPPER
    low[7:14], high[7:14] = JOINT_LOWER, JOINT_UPPER
    low[29], high[29] = -1.0, 3.0
    low[30], high[30] = 0.0, 1.0
    low[37], high[37] = -1.0, 1.0
    if config.target == "pose":
        low[OBS_DIM:OBS_DIM + 3], high[OBS_DIM:OBS_DIM + 3] = -math.pi, math.pi  # rotation error
        low[OBS_DIM + 3:OBS_DIM + POSE_SLOTS], high[OBS_DIM + 3:OBS_DIM + POSE_SLOTS] = -1.0, 1.0
    _bound_joint_motion(config, joint_motion_slots(config)[0], low, high)
    _bound_obstacles(config, obstacle_slots(config)[0], low, high)
    return low, high


def _state_bounds(config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    low, high = np.full(state_dim(config), -POS_BOUND), np.full(state_dim(config), POS_BOUND)
    low[0:14], high[0:14] = np.tile(JOINT_LOWER, 2), np.tile(JOINT_UPPER, 2)
    low[32], high[32] = -1.0, 3.0
    low[33], high[33] = 0.0, 1.0
    if config.target == "pose":
        low[STATE_DIM:STATE_DIM + POSE_SLOTS], high[STATE_DIM:STATE_DIM + POSE_SLOTS] = -math.pi, math.pi
    _bound_joint_motion(config, joint_motion_slots(config)[1], low, high)
    _bound_obstacles(config, obstacle_slots(config)[1], low, high)
    return low, high


def _bound_obstacles(config: EnvConfig, start: int, low: np.ndarray, high: np.ndarray) -> None:
    """Widens the obstacle slots from ``start`` on by the farthest a moving obstacle can travel in an episode."""
    scenario = config.scenario()
    if scenario is not None:
        bound = POS_BOUND + scenario.max_speed * config.max_steps * config.dt
        low[start:], high[start:] = -bound, bound


def _bound_joint_motion(config: EnvConfig, start: int, low: np.ndarray, high: np.ndarray) -> None:
    """Bounds the ``observe_joint_motion`` slots from ``start`` on (when they are on) by the largest joint speed one
    step can produce: ``max_joint_speed``, or a whole joint range per step in ``absolute`` mode (rad/s), with room
    for the rounding of ``(q_t - q_{t-1}) / dt``."""
    if not config.observe_joint_motion:
        return
    if config.action_mode == "absolute":
        speed = (JOINT_UPPER - JOINT_LOWER) / config.dt
    else:
        speed = np.full(NUM_JOINTS, config.max_joint_speed)
    high[start:start + JOINT_MOTION_SLOTS] = np.tile(speed * (1.0 + 1e-9), 2)
    low[start:start + JOINT_MOTION_SLOTS] = -high[start:start + JOINT_MOTION_SLOTS]


_COMPILED_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))
"""Action dtypes the compiled stacking takes as they are (float16 and longer floats are converted first)."""


@numba.njit(cache=True)
def _stack_actions(first, second, out):  # pragma: no cover - compiled
    """Writes both arms' actions (7,) into ``out`` (2, 7) as float64; True when every entry is finite."""
    finite = True
    for j in range(out.shape[1]):
        out[0, j], out[1, j] = first[j], second[j]
        finite &= math.isfinite(out[0, j]) and math.isfinite(out[1, j])
    return finite


def validate_actions(actions: Any, agents: list[str]) -> np.ndarray:
    """Checks an action dict and stacks it.

    Args:
        actions: ``{agent: array of shape (7,)}`` for exactly the live agents.
        agents: The live agents (both arms).

    Returns:
        The actions in agent order, float64. Shape: (2, 7).

    Raises:
        ValueError: naming the agent, the bad value and what is allowed.
    """
    if not isinstance(actions, dict):
        raise ValueError(f"actions must be a dict {{agent: array of shape (7,)}}, got {type(actions).__name__}")
    if len(actions) != len(agents) or any(a not in actions for a in agents):
        missing, unknown = sorted(set(agents) - set(actions)), sorted(set(actions) - set(agents), key=str)
        raise ValueError(f"actions must have exactly the keys {agents}; missing {missing}, unknown {unknown}")
    arrays = [np.asarray(actions[agent]) for agent in agents]
    for agent, a in zip(agents, arrays):
        if a.dtype.kind != "f":
            raise ValueError(f"action of {agent!r} must be a float array, got dtype {a.dtype} ({actions[agent]!r})")
        if a.shape != (NUM_JOINTS,):
            raise ValueError(f"action of {agent!r} must have shape ({NUM_JOINTS},), got shape {a.shape}")
    out = np.empty((len(agents), NUM_JOINTS))
    if not _stack_actions(*(a if a.dtype in _COMPILED_DTYPES else a.astype(np.float64) for a in arrays), out):
        agent = agents[int(np.argmin(np.isfinite(out).all(-1)))]
        values = out[agents.index(agent)].tolist()
        raise ValueError(f"action of {agent!r} must be finite (allowed range [-1, 1]), got {values}")
    return out


class DualArmParallelEnv(ParallelEnv):
    """The dual-arm environment (see the module docstring for the full card)."""

    metadata = {"name": "dual_arm_v1", "render_modes": ["human", "rgb_array"], "render_fps": 20,
                "is_parallelizable": True}

    def __init__(self, config: EnvConfig | dict | None = None, render_mode: str | None = None, **overrides: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.config = make_config(config, overrides)
        self.render_mode = render_mode
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.sim = DualArmSim(self.config)
        self._reward_keys = tuple(f"{REWARD_PREFIX}{name}" for name in self.sim.rewards.names)
        """The infos' keys of the reward terms (``reward/<name>``), made once."""
        self.base_poses = {a: self.sim.base_poses[i].copy() for i, a in enumerate(AGENTS)}
        self._rng = np.random.default_rng()
        self._renderer = None
        low, high = _state_bounds(self.config)
        self.state_space = spaces.Box(low, high, dtype=np.float64)

    # PettingZoo checks that these return the same object every call
    @functools.cache  # noqa: B019 - two agents, lives as long as the env
    def observation_space(self, agent: str) -> spaces.Box:
        """Observation space of ``agent`` (shape (:func:`~marl_arms.envs.simulator.observation_dim`,): 38 by
        default)."""
        self._check_agent(agent)
        low, high = _observation_bounds(self.config)
        return spaces.Box(low, high, dtype=np.float64)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        """Action space of ``agent``: ``Box(-1, 1, (7,))``."""
        self._check_agent(agent)
        return spaces.Box(-1.0, 1.0, (NUM_JOINTS,), dtype=np.float32)

    def _check_agent(self, agent: str) -> None:
        if agent not in AGENTS:
            raise ValueError(f"unknown agent {agent!r}; agents are {list(AGENTS)}")

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Starts an episode; ``options={"episode": Episode}`` starts a given one instead of sampling."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        episode = (options or {}).get("episode")
        if episode is None:
            episode = self.sim.sample_episode(self._rng)
        else:
            episode = self._check_episode(episode)
        self.sim.reset(episode)
        self.agents = self.possible_agents[:]
        obs = self.sim.observations()
        return {a: obs[i] for i, a in enumerate(self.agents)}, self._infos(None, [0, 0])

    def _check_episode(self, episode: Episode) -> Episode:
        shape = (self.config.max_steps + 1, 2, NUM_JOINTS)
        q0, target_q = np.asarray(episode.q0, dtype=np.float64), np.asarray(episode.target_q, dtype=np.float64)
        if q0.shape != (2, NUM_JOINTS) or target_q.shape != shape:
            raise ValueError(f"episode needs q0 of shape (2, 7) and target_q of shape {shape}, "
                             f"got {q0.shape} and {target_q.shape}")
        return Episode(q0, target_q, episode.obstacles)

    def step(self, actions: dict[str, np.ndarray]):
        """Steps both arms; see the module docstring for the returned dicts."""
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        result = self.sim.step(validate_actions(actions, self.agents))
        obs = self.sim.observations()
        truncated = self.sim.t >= self.config.max_steps
        agents = self.agents
        observations = {a: obs[i] for i, a in enumerate(agents)}
        reward = result.reward.tolist()
        rewards = {a: reward[i] for i, a in enumerate(agents)}
        terminations = {a: False for a in agents}
        truncations = {a: truncated for a in agents}
        infos = self._infos(result.terms, result.clipped.tolist())
        if truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _infos(self, terms: np.ndarray | None, clipped: list[int]) -> dict[str, dict]:
        sim, d = self.sim, self.config.collision_threshold
        target, euler = sim.target_pos[sim.t].copy(), sim.target_euler[sim.t].copy()
        q, ee = sim.q.copy(), sim.ee_pos.copy()
        error, self_d, clearance = sim.pos_error.tolist(), sim.self_distance.tolist(), float(sim.clearance)
        keys = self._reward_keys
        per_agent = terms.T.tolist() if terms is not None else [[0.0] * len(keys)] * 2
        success = self.config.success_threshold
        obstacles = sim.obstacles is not None
        cost = near_collision_of_step(clearance, self_d, d, self.config.cost_margin,
                                      sim.obstacle_clearance.tolist() if obstacles else None)
        dynamics = self._dynamics_infos() if self.config.dynamics_infos else None
        infos = {}
        for i, agent in enumerate(self.possible_agents):
            info = {
                "q": q[i], "ee_pos": ee[i], "target_pos": target[i], "target_euler": euler[i],
                "pos_error": error[i], "clearance": clearance, "collision": clearance < d,
                "self_distance": self_d[i], "self_collision": self_d[i] < d, "joints_clipped": clipped[i],
                "success": error[i] < success, "step": sim.t, "cost": cost,
            }
            info.update(zip(keys, per_agent[i]))
            if self.config.target == "pose":
                info["target_rot"], info["orient_error"] = sim.target_rot[sim.t][i].copy(), float(sim.orient_error[i])
            if dynamics:
                info.update(dynamics[i])
            if obstacles:
                info["obstacle_clearance"] = float(sim.obstacle_clearance[i])
                info["obstacle_collision"] = bool(sim.obstacle_clearance[i] < d)
            infos[agent] = info
        return infos

    def _dynamics_infos(self) -> list[dict]:
        """Each agent's ``joint_torque``, ``energy_j``, ``effort`` and ``peak_torque_share`` of the last step."""
        sim = self.sim
        energy, effort, peak = step_costs(sim.torque, sim.step_velocity, sim.dynamics.config.array("torque_limits"),
                                          self.config.dt)
        return [{"joint_torque": sim.torque[i].copy(), "energy_j": float(energy[i]), "effort": float(effort[i]),
                 "peak_torque_share": float(peak[i])} for i in range(2)]

    def state(self) -> np.ndarray:
        """The global state (shape (:func:`~marl_arms.envs.simulator.state_dim`,): 37 by default)."""
        return self.sim.state()

    def render(self) -> np.ndarray | None:
        """Draws both arms, the targets and the clearance (``rgb_array``: returns an image)."""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            from marl_arms.evaluation.rendering import ArmRenderer

            self._renderer = ArmRenderer(self.config, human=self.render_mode == "human")
        image = self._renderer.draw(self.sim)
        return image if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        """Releases the renderer's figure."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state
