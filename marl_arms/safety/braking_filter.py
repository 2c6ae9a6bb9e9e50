"""The safety filter of torque-driven arms (``dynamics: torque``): a step is taken only when the arms can still brake.

A torque-driven arm carries its velocity and its torques are bounded, so the kinematic filter's one-step projection
(:class:`marl_arms.safety.filter.SafetyFilter`, which assumes an arm can stop within a step) does not hold here.
:class:`BrakingFilter` keeps the guarantee with a fallback that is always known to be safe, the standard argument of
shielding with a backup controller:

1. Each candidate step (the controller's joint targets scaled towards the joints now, per arm by the speed pairs of
   :func:`~marl_arms.safety.safe_motion.speed_pairs`; the first that passes is taken, full speed first) is simulated
   with the drives' twin (:class:`marl_arms.robot.drives.TorchDrives`, equal to the env's drives to 1e-9), **and then
   ``braking_steps`` more steps holding the joints where the candidate step ends** (the drives' braking within their
   torque limits). The candidate is kept when, at every one of those step ends, the inter-arm clearance is at least
   ``min(D + margin, clearance now)`` and both self distances at least ``D``.
2. Where no candidate passes, the arms keep braking towards the hold target of the last kept step: that is the very
   trajectory whose braking was checked when it was kept (the drives are deterministic), so it is safe by induction
   from an episode's start, where the arms rest in a collision-free configuration (the hold target is then the
   start).

The checks are at the env's step ends, as the referee's contact count is. The braking is checked for
``braking_steps`` steps (0.3 s by default, by when critically damped drives at 4 Hz have settled to a fraction of a
millimetre); beyond that the arms converge on the checked hold target.

**Static obstacles** (``config.obstacles`` without moving ones) are more limits of the same check: at every step end
of a candidate and its braking, each arm's clearance to the obstacles (the exact capsule distances of
:mod:`marl_arms.robot.obstacle_distance`, read from the state) is at least ``min(D + margin, that clearance now)``. An
obstacle that does not move leaves the induction as it is. **Moving obstacles are refused**: one can run into an arm
that has already stopped, so no braking backup is safe against it (the kinematic filter covers them as best effort).
Task-space actions are refused too.
"""

from __future__ import annotations

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.controllers import actions_towards
from marl_arms.envs.layout_spec import STATE_TIME_LEFT, joint_motion_slots
from marl_arms.robot.drives import TorchDrives
from marl_arms.robot.geometry import DualArmGeometry
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, NUM_JOINTS
from marl_arms.robot.obstacles import ObstacleBatch
from marl_arms.robot.torch_dynamics import TorchDualArmDynamics
from marl_arms.safety.obstacle_margin import ObstacleClearance, state_obstacles
from marl_arms.safety.safe_motion import DEFAULT_MARGIN, check_safety_filter, speed_pairs

BRAKING_LEVELS = (1.0, 0.5, 0.0)
"""Speed factors tried per arm (no back-off: braking is the fallback)."""
BRAKING_STEPS = 6
"""Steps of braking checked after each candidate step."""


def check_braking_config(config: EnvConfig) -> None:
    """Raises ``ValueError`` naming what :class:`BrakingFilter` does not cover."""
    if config.dynamics != "torque":
        raise ValueError(f"the braking filter is for dynamics 'torque' (the kinematic arms have SafetyFilter), got "
                         f"{config.dynamics!r}")
    scenario = config.scenario()
    if scenario is not None and scenario.moving_kinds:
        raise ValueError(f"the braking filter covers static obstacles only, got moving ones "
                         f"{list(scenario.moving_kinds)}: a moving obstacle can reach an arm that has stopped, so no "
                         "braking backup is safe against it (dynamics 'kinematic' has a best-effort filter for them)")
    if config.action_mode == "task":
        raise ValueError("the braking filter takes joint actions: action_mode 'delta' or 'absolute', got 'task'")


class BrakingFilter:
    """The safety filter of torque-driven arms (the module's docstring says how and why it holds).

    Args:
        config: The env (``dynamics: torque``, static obstacles or none, joint actions).
        margin: Clearance kept above D where the arms are not already closer (m).
        braking_steps: Steps of braking checked after each candidate step.
    """

    def __init__(self, config: EnvConfig, margin: float = DEFAULT_MARGIN, braking_steps: int = BRAKING_STEPS) -> None:
        check_braking_config(config)
        check_safety_filter(margin, BRAKING_LEVELS)
        if isinstance(braking_steps, bool) or not isinstance(braking_steps, int) or braking_steps < 1:
            raise ValueError(f"braking_steps must be an integer >= 1, got {braking_steps!r}")
        self.config, self.margin, self.braking_steps = config, float(margin), braking_steps
        self._geometry = DualArmGeometry.from_config(config, torch.float64)
        dynamics = TorchDualArmDynamics(config.resolved_base_poses())
        self._drives = TorchDrives(dynamics, config.dt, config.drive_substeps, config.drive_frequency_hz,
                                   config.drive_damping_ratio, config.max_joint_speed)
        self._pairs = speed_pairs(BRAKING_LEVELS)[:-1]  # the forward pairs; (0, 0) is the fallback's
        self._lo, self._hi = (torch.as_tensor(v) for v in (JOINT_LOWER, JOINT_UPPER))
        self._velocity = joint_motion_slots(config)[1]
        scenario = config.scenario()
        self._obstacle_kinds = () if scenario is None else tuple(scenario.static_kinds)
        self._hold: torch.Tensor | None = None
        """Per row, the joints the last kept step brakes towards. Shape: (E, 2, 7)."""

    def step(self, state: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`__call__` on what the env's global states (E, S) hold: the joints, the drives' velocities and
        whether the episode starts (the share of it left is 1)."""
        q = state[:, : 2 * NUM_JOINTS].reshape(-1, 2, NUM_JOINTS)
        qd = state[:, self._velocity:self._velocity + 2 * NUM_JOINTS].reshape(-1, 2, NUM_JOINTS)
        return self(q, qd, actions, state[:, STATE_TIME_LEFT] >= 1.0, self.obstacles(state))

    def obstacles(self, state: np.ndarray) -> ObstacleBatch | None:
        """The static obstacles the global states (E, S) describe (world frame, float64); None without obstacles."""
        if not self._obstacle_kinds:
            return None
        return state_obstacles(state, self.config, self._obstacle_kinds)[0]

    def targets(self, q: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The joint targets that ``actions`` name (the env's kinematic step, clipped to the limits). (E, 2, 7)."""
        a = actions.clamp(-1.0, 1.0)
        if self.config.action_mode == "absolute":
            raw = 0.5 * (self._hi + self._lo) + a * 0.5 * (self._hi - self._lo)
        else:
            raw = q + a * (self.config.max_joint_speed * self.config.dt)
        return torch.minimum(torch.maximum(raw, self._lo), self._hi)

    def _brakes_safely(self, q: torch.Tensor, qd: torch.Tensor, target: torch.Tensor, floor: torch.Tensor,
                       obstacle_floor: tuple[ObstacleClearance, torch.Tensor, torch.Tensor] | None = None
                       ) -> tuple[torch.Tensor, torch.Tensor]:
        """Whether the step to ``target`` and ``braking_steps`` of holding where it ends keep every step end's
        clearance ``>= floor`` (R,), self distances ``>= D`` and, with ``obstacle_floor`` = ``(clearance, rows (R,),
        floor (R, 2))``, each arm's obstacle clearance ``>= floor``; and where the step ends (the hold target)."""
        d = self.config.collision_threshold
        q, qd, _ = self._drives.step(q, qd, target)
        hold, safe = q, torch.ones(len(q), dtype=torch.bool)
        for k in range(self.braking_steps + 1):
            if k:
                q, qd, _ = self._drives.step(q, qd, hold)
            _, clearance, self_d = self._geometry(q)
            safe &= (clearance >= floor) & (self_d >= d).all(-1)
            if obstacle_floor is not None:
                measure, rows, arm_floor = obstacle_floor
                safe &= (measure(q[None], rows)[0] >= arm_floor).all(-1)
        return safe, hold

    def __call__(self, q: np.ndarray, qd: np.ndarray, actions: np.ndarray, starting: np.ndarray,
                 obstacles: ObstacleBatch | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Filters one step of actions.

        Args:
            q: Joint angles of both arms (rad). Shape: (E, 2, 7).
            qd: Their velocities (rad/s, the drives'). Shape: (E, 2, 7).
            actions: The controller's actions. Shape: (E, 2, 7).
            starting: Rows whose episode starts now (the arms at rest; their hold target becomes ``q``). Shape: (E,).
            obstacles: With ``config.obstacles``, each row's static obstacles (:meth:`obstacles`; required); None
                without.

        Returns:
            ``(actions (E, 2, 7), intervened (E,) bool)``; rows it left alone hold the input actions unchanged.
        """
        q_t, qd_t, a_t = (torch.as_tensor(np.asarray(x, dtype=np.float64)) for x in (q, qd, actions))
        if q_t.shape != a_t.shape or qd_t.shape != a_t.shape or q_t.shape[1:] != (2, NUM_JOINTS):
            raise ValueError(f"q, qd and actions must all have shape (E, 2, {NUM_JOINTS}), got {tuple(q_t.shape)}, "
                             f"{tuple(qd_t.shape)} and {tuple(a_t.shape)}")
        starting = torch.as_tensor(np.asarray(starting, dtype=bool))
        if self._hold is None or len(self._hold) != len(q_t):
            self._hold, starting = q_t.clone(), torch.ones(len(q_t), dtype=torch.bool)
        self._hold[starting] = q_t[starting]
        _, clearance, _ = self._geometry(q_t)
        kept_above = self.config.collision_threshold + self.margin
        floor = torch.clamp(clearance, max=kept_above)
        wanted = self.targets(q_t, a_t)
        c, e = len(self._pairs), len(q_t)
        obstacle_floor = self._obstacle_floor(obstacles, q_t, c, kept_above)
        # every candidate at once (C * E rows, candidate-major): the twin's cost is per call more than per row
        target = (q_t + self._pairs.to(q_t.dtype)[:, None, :, None] * (wanted - q_t)).reshape(c * e, 2, NUM_JOINTS)
        safe, hold = self._brakes_safely(q_t.repeat(c, 1, 1), qd_t.repeat(c, 1, 1), target, floor.repeat(c),
                                         obstacle_floor)
        safe, target, hold = safe.reshape(c, e), target.reshape(c, e, 2, NUM_JOINTS), hold.reshape(c, e, 2, NUM_JOINTS)
        found, kept = safe.any(0), torch.where(safe.any(0), safe.to(torch.uint8).argmax(0), -1)
        rows = torch.arange(e)[found]
        chosen = self._hold.clone()  # the fallback: keep braking towards the last kept step's hold target
        chosen[rows], self._hold[rows] = target[kept[rows], rows], hold[kept[rows], rows]
        intervened = (kept != 0).numpy()
        slowed = actions_towards(chosen.numpy(), q_t.numpy(), self.config)
        return np.where(intervened[:, None, None], slowed, actions), intervened

    def _obstacle_floor(self, obstacles: ObstacleBatch | None, q: torch.Tensor, candidates: int, kept_above: float
                        ) -> tuple[ObstacleClearance, torch.Tensor, torch.Tensor] | None:
        """The obstacle limits of the ``candidates * E`` checked rows (candidate-major): the clearance, each row's
        env row, and each arm's floor ``min(D + margin, its obstacle clearance now)`` (C·E, 2); None without
        obstacles. Raises ``ValueError`` where the obstacles do not match the config or the batch."""
        if obstacles is None and not self._obstacle_kinds:
            return None
        e = len(q)
        if obstacles is None or obstacles.kinds != self._obstacle_kinds or obstacles.num_episodes != e:
            got = "None" if obstacles is None else f"{list(obstacles.kinds)} for {obstacles.num_episodes} rows"
            raise ValueError(f"obstacles must have the static slots {list(self._obstacle_kinds)} for each of the {e} "
                             f"rows (BrakingFilter.obstacles(state)), got {got}")
        measure = ObstacleClearance(self._geometry.fk, self.config.link_radii, obstacles)
        rows = torch.arange(e)
        arm_floor = torch.clamp(measure(q[None], rows)[0], max=kept_above)  # (E, 2)
        return measure, rows.repeat(candidates), arm_floor.repeat(candidates, 1)
