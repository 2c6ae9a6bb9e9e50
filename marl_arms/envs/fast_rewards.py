"""Compiled reward terms for the single-env ParallelEnv (numba), an accelerator of :class:`RewardTerms`.

Evaluating seven tiny numpy expressions costs ~20 µs of per-call overhead in a single environment, more than the
kinematics and coal together. This module evaluates the same terms, with the same weights, parameters and summation
order, in one compiled call. :mod:`marl_arms.envs.rewards` stays the definition: ``tests/envs/test_fast_rewards.py``
proves the two equal, and a config that names a term this kernel does not know falls back to :class:`RewardTerms`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from marl_arms.envs.rewards import RewardTerms
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER

KERNEL_IDS = {"position_error_l2": 0, "position_error_tanh": 1, "motion_l1": 2, "collision": 3,
              "clearance_hinge": 4, "self_collision": 5, "clearance_barrier": 6, "orientation_error": 7,
              "orientation_error_tanh": 8, "joint_pos_limits": 9, "obstacle_collision": 10,
              "obstacle_clearance_hinge": 11}
PARAM_NAMES = {"position_error_tanh": "std", "clearance_hinge": "margin", "clearance_barrier": "rate",
               "orientation_error_tanh": "std", "joint_pos_limits": "margin",
               "obstacle_clearance_hinge": "margin"}


@numba.njit(cache=True)
def _reward_kernel(ids, weights, params, pos_error, dq, clearance, prev_clearance, self_distance, threshold,
                   orient_error, q, obstacle_clearance, lower, upper, values, total):  # pragma: no cover - compiled
    total[:] = 0.0
    for k in range(ids.shape[0]):
        for arm in range(2):
            term = ids[k]
            if term == 0:
                v = pos_error[arm]
            elif term == 1:
                v = 1.0 - math.tanh(pos_error[arm] / params[k])
            elif term == 2:
                v = 0.0
                for j in range(dq.shape[1]):
                    v += abs(dq[arm, j])
            elif term == 3:
                v = 1.0 if clearance < threshold else 0.0
            elif term == 4:
                gap = (threshold + params[k]) - clearance
                v = gap if gap > 0.0 else 0.0
            elif term == 7:
                v = orient_error[arm]
            elif term == 8:
                v = 1.0 - math.tanh(orient_error[arm] / params[k])
            elif term == 9:
                v = 0.0
                for j in range(q.shape[1]):
                    below = lower[j] + params[k] - q[arm, j]
                    above = q[arm, j] - (upper[j] - params[k])
                    v += (below if below > 0.0 else 0.0) + (above if above > 0.0 else 0.0)
            elif term == 10:
                v = 1.0 if obstacle_clearance[arm] < threshold else 0.0
            elif term == 11:
                gap = (threshold + params[k]) - obstacle_clearance[arm]
                v = gap if gap > 0.0 else 0.0
            elif term == 6:
                violation = (1.0 - params[k]) * (prev_clearance - threshold) - (clearance - threshold)
                v = violation if violation > 0.0 else 0.0
            else:
                v = 1.0 if self_distance[arm] < threshold else 0.0
            values[k, arm] = weights[k] * v
            total[arm] += values[k, arm]


ZERO_ORIENT = np.zeros(2)
"""The orientation error with position targets."""
NO_Q = np.zeros((2, 7))
"""Joint angles for callers whose terms do not read them."""
NO_OBSTACLES = np.full(2, np.inf)
"""The obstacle clearance without obstacles."""


class CompiledRewardTerms:
    """The terms of a :class:`RewardTerms` evaluated for one environment in one compiled call.

    Args:
        terms: The resolved terms; every one must be in :data:`KERNEL_IDS` (see :meth:`supports`).
    """

    def __init__(self, terms: RewardTerms) -> None:
        resolved = terms.resolved
        self.names = terms.names
        self._ids = np.array([KERNEL_IDS[name] for name, _, _ in resolved], dtype=np.int64)
        self._weights = np.array([w for _, w, _ in resolved], dtype=np.float64)
        self._params = np.array([p.get(PARAM_NAMES.get(name, ""), 0.0) for name, _, p in resolved], dtype=np.float64)

    @staticmethod
    def supports(terms: RewardTerms) -> bool:
        """True when every term of ``terms`` has a compiled twin."""
        return all(name in KERNEL_IDS for name, _, _ in terms.resolved)

    def __call__(self, pos_error: np.ndarray, dq: np.ndarray, clearance: float, prev_clearance: float,
                 self_distance: np.ndarray, threshold: float, orient_error: np.ndarray = ZERO_ORIENT,
                 q: np.ndarray = NO_Q, obstacle_clearance: np.ndarray = NO_OBSTACLES) -> tuple[np.ndarray, np.ndarray]:
        """``(reward (2,), weighted value of each term (K, 2))`` for one environment (``q``: joint angles, (2, 7);
        ``obstacle_clearance``: each arm's, (2,))."""
        values, total = np.empty((len(self._ids), 2)), np.empty(2)
        _reward_kernel(self._ids, self._weights, self._params, pos_error, dq, clearance, prev_clearance, self_distance,
                       threshold, orient_error, q, obstacle_clearance, JOINT_LOWER, JOINT_UPPER, values, total)
        return total, values
