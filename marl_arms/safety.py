"""A safety filter for any controller: it never steps the arms into a collision.

Each step the filter takes the controller's actions for both arms and turns them into the joint motion
``Δq = q_next - q`` they ask for. It then tries slowed-down versions ``q + (α_0 Δq_0, α_1 Δq_1)`` with each ``α``
from ``levels``, most motion first: both arms as asked, then one arm or both slowed, down to both standing still.
It keeps the first candidate whose inter-arm clearance and both self distances stay at least ``D + margin``. Where the
arms are already closer than that, it keeps the first candidate that does not bring them closer. Standing still
always qualifies, so an episode that starts collision-free never goes below D. The filter's distances are the batched
env's torch capsule kernels, equal to coal's within 1e-6 m (``tests/test_batched_env.py``), far inside the margin.

This is a shield in its simplest form: a verified layer between a learned policy and the robot. The evaluation
reports how often it stepped in (``safety_filter_interventions``: the share of env-steps it changed). It does not
make the policy better: a policy that keeps pushing into the other arm is stopped there, and its error stays.
"""

from __future__ import annotations

import itertools

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.controllers import actions_towards
from marl_arms.evaluation import Controller
from marl_arms.kinematics import JOINT_LOWER, JOINT_UPPER, NUM_JOINTS

DEFAULT_LEVELS = (1.0, 0.5, 0.25, 0.0)
"""Speed factors tried per arm (the filter tries every pair, the largest total motion first)."""
TOLERANCE = 1e-5
"""Below ``D + TOLERANCE`` only standing still is accepted (m; covers the kernels' rounding against coal)."""


def _check(margin: float, levels: tuple[float, ...]) -> None:
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0.0 <= margin <= 0.1:
        raise ValueError(f"safety filter margin must be a number in [0, 0.1] m, got {margin!r}")
    bad = [v for v in levels if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0]
    if bad or 1.0 not in levels or 0.0 not in levels:
        raise ValueError(f"safety filter levels must be numbers in [0, 1] including 1 and 0, got {list(levels)!r}")


class SafetyFilter:
    """Slows the arms' motion where it would bring them closer than ``D + margin`` (see the module docstring).

    Args:
        config: The env the actions are for (action mode, speed, layout, radii, D).
        margin: Clearance kept above D where the arms are not already closer (m).
        levels: Speed factors per arm; must include 1 (no change) and 0 (stand still).
    """

    def __init__(self, config: EnvConfig, margin: float = 0.003, levels: tuple[float, ...] = DEFAULT_LEVELS) -> None:
        _check(margin, tuple(levels))
        from marl_arms.batched_env import BatchedDualArmEnv  # the torch distance kernels, as a geometry engine

        self.config, self.margin = config, float(margin)
        self._geometry = BatchedDualArmEnv(config, 1, dtype=torch.float64).geometry
        pairs = sorted(itertools.product(sorted(set(levels), reverse=True), repeat=2), key=lambda p: -sum(p))
        self._alphas = np.array(pairs)  # (C, 2): (1, 1) first, (0, 0) last
        self._lo, self._hi = np.asarray(JOINT_LOWER), np.asarray(JOINT_UPPER)
        self._mid, self._half = 0.5 * (self._hi + self._lo), 0.5 * (self._hi - self._lo)
        self._scale = config.max_joint_speed * config.dt

    def next_q(self, q: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The configuration the env steps to (as the env's action mode and joint limits). Shape: (E, 2, 7)."""
        a = np.clip(actions, -1.0, 1.0)
        raw = q + a * self._scale if self.config.action_mode == "delta" else self._mid + a * self._half
        return np.clip(raw, self._lo, self._hi)

    def __call__(self, q: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Filters one step of actions.

        Args:
            q: Joint angles of both arms (rad). Shape: (E, 2, 7).
            actions: The controller's actions. Shape: (E, 2, 7).

        Returns:
            ``(actions (E, 2, 7), intervened (E,) bool)``; rows it left alone hold the input actions unchanged.
        """
        q, actions = np.asarray(q, dtype=np.float64), np.asarray(actions, dtype=np.float64)
        if q.shape != actions.shape or q.shape[1:] != (2, NUM_JOINTS):
            raise ValueError(f"q and actions must both have shape (E, 2, {NUM_JOINTS}), got {q.shape} and "
                             f"{actions.shape}")
        e, c = len(q), len(self._alphas)
        step = self.next_q(q, actions) - q
        cand = q[None] + self._alphas[:, None, :, None] * step[None]  # (C, E, 2, 7)
        _, clearance, self_d = self._geometry(torch.as_tensor(np.concatenate([q[None], cand]).reshape(-1, 2, 7)))
        clearance, self_d = clearance.numpy().reshape(c + 1, e), self_d.numpy().reshape(c + 1, e, 2)
        ok = (clearance[1:] >= self._required(clearance[0])) & (self_d[1:] >= self._required(self_d[0])).all(-1)
        ok[-1] = True  # standing still
        pick = ok.argmax(0)  # the first acceptable candidate per env
        out = np.where((pick == 0)[:, None, None], actions, actions_towards(cand[pick, np.arange(e)], q, self.config))
        return out, pick > 0

    def _required(self, current: np.ndarray) -> np.ndarray:
        """Smallest acceptable next distance: ``D + margin``, or the current one where closer (m)."""
        d = self.config.collision_threshold
        return np.minimum(d + self.margin, np.maximum(current, d + TOLERANCE))


class FilteredController:
    """A controller with a :class:`SafetyFilter` in front of the env; counts its interventions.

    Args:
        controller: ``controller(obs (E, 2, 38), state (E, 37)) -> actions (E, 2, 7)``.
        config: The env config (see :class:`SafetyFilter`).
        margin: See :class:`SafetyFilter`.
    """

    def __init__(self, controller: Controller, config: EnvConfig, margin: float = 0.003) -> None:
        self.controller, self.filter = controller, SafetyFilter(config, margin)
        self.steps = self.interventions = 0

    def __call__(self, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        q = state[:, : 2 * NUM_JOINTS].reshape(-1, 2, NUM_JOINTS)
        actions, intervened = self.filter(q, np.asarray(self.controller(obs, state), dtype=np.float64))
        self.steps += len(q)
        self.interventions += int(intervened.sum())
        return actions

    @property
    def intervention_rate(self) -> float:
        """Share of env-steps whose actions the filter changed."""
        return self.interventions / max(self.steps, 1)


def evaluate_with_filter(controller: Controller, config: EnvConfig, episodes: int = 1000, seed: int = 10_000,
                         margin: float = 0.003) -> dict:
    """:func:`marl_arms.evaluation.evaluate` of ``controller`` behind a :class:`SafetyFilter`.

    Returns:
        The evaluation metrics plus ``safety_filter_interventions`` (share of env-steps changed) and
        ``safety_filter_margin_m``.
    """
    from marl_arms.evaluation import evaluate

    filtered = FilteredController(controller, config, margin)
    metrics = evaluate(filtered, config, episodes, seed)
    metrics.update(safety_filter_interventions=filtered.intervention_rate, safety_filter_margin_m=float(margin))
    return metrics
