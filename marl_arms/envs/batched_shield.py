"""The batched env's in-the-loop safety filter (shielded training) and its answers for shield distillation.

Each step's actions pass :func:`marl_arms.safety.safe_motion.safe_step` before the env steps them: the same choice as
:class:`marl_arms.safety.filter.SafetyFilter` makes at evaluation, so no step goes below D. :class:`BatchedShield`
reads the current state only (nothing is stepped), so it also answers "what would the filter do with these actions"
(the targets of :meth:`trainers.rsl_rl_env.MultiAgentVecEnv.shield`).

With obstacles, the caller passes each env's obstacles at this step, the moving ones grown by what they can move in
one step (:func:`marl_arms.safety.obstacle_margin.inflate_moving`), and every arm keeps ``D + margin`` from them too.
"""

from __future__ import annotations

import math

import torch

from marl_arms.control.task_space import joint_step_of, task_actions
from marl_arms.envs.batched_actions import ActionMap
from marl_arms.robot.geometry import DualArmGeometry
from marl_arms.robot.obstacles import ObstacleBatch
from marl_arms.safety.obstacle_margin import ObstacleClearance
from marl_arms.safety.safe_motion import (
    DEFAULT_LEVELS,
    check_safety_filter,
    reachable_box,
    safe_step,
    speed_margin,
    speed_pairs,
)

Current = tuple[torch.Tensor, torch.Tensor]
"""``(clearance (N,), self distance (N, 2))`` at the current joint angles (m)."""


def check_training_filter(margin: float | None, weight: float) -> None:
    """Raises ``ValueError`` naming a bad in-the-loop safety filter setting (see
    :class:`marl_arms.envs.batched_env.BatchedDualArmEnv`)."""
    if margin is not None:
        check_safety_filter(margin)
    if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not math.isfinite(weight):
        raise ValueError(f"safety_filter_weight must be a finite number, got {weight!r}")
    if weight and margin is None:
        raise ValueError(f"safety_filter_weight={weight!r} needs the filter in the loop: set safety_filter_margin "
                         "(e.g. 0.003) or the weight to 0")


class BatchedShield:
    """Slows each env's actions per arm where they would come closer than ``D + margin``.

    Args:
        geometry: The env's geometry (the distances of the candidates).
        action_map: The env's action semantics (its config's ``link_radii`` are the obstacle distances' links).
        threshold: The collision threshold D (m).
    """

    def __init__(self, geometry: DualArmGeometry, action_map: ActionMap, threshold: float) -> None:
        self.geometry, self.action_map, self.threshold = geometry, action_map, threshold
        self._pairs = speed_pairs(DEFAULT_LEVELS)
        self._link_radii = tuple(action_map.config.link_radii)

    def filter_actions(self, q: torch.Tensor, current: Current, actions: torch.Tensor, margin: float | torch.Tensor,
                       obstacles: ObstacleBatch | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Joint-space actions slowed per arm where they would come closer than D + margin.

        Args:
            q: Joint angles now, joint first. Shape: (7, 2, N).
            current: The distances at ``q``.
            actions: Validated joint-space actions (``delta`` or ``absolute``). Shape: (N, 2, 7).
            margin: Clearance to keep above D (m), a number or one per env (shape (N,)).
            obstacles: Each env's obstacles to keep clear (E = N; world frame, the env's dtype), moving ones already
                grown by ``max_speed · dt``; None: none.

        Returns:
            ``(actions, slowdown, changed)`` of shapes (N, 2, 7), (N, 2), (N,): rows the filter left alone
            (``changed`` False) hold the input actions; the slowdown is ``1 - α``, the share of each arm's motion it
            took away (above 1 where the arm backed off; 0 for a slide that keeps the motion's size).
        """
        m = self.action_map
        q_next, _ = m.next_q(q, actions)
        q_now, step = q.permute(2, 1, 0), (q_next - q).permute(2, 1, 0)
        box = reachable_box(q_now, m.lo.flatten(), m.hi.flatten(), m.joint_mode, m.scale)
        clearance = None if obstacles is None else ObstacleClearance(self.geometry.fk, self._link_radii, obstacles)
        q_next, alpha, changed = safe_step(q_now, step, current, lambda x: self.geometry(x)[1:], self._pairs, box,
                                           self.threshold, margin, clearance)
        new = m.as_actions(q_now, q_next)
        return torch.where(changed[:, None, None], new.clamp(-1.0, 1.0), actions), 1.0 - alpha, changed

    def shield_actions(self, q: torch.Tensor, current: Current, actions: torch.Tensor, margin: float,
                       fast_margin: float | None = None, obstacles: ObstacleBatch | None = None
                       ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`filter_actions` in the env's own action space.

        Joint-space actions go to the filter as they are. Task-space actions are mapped to the joint steps they ask
        for, filtered, and the filter's joint steps mapped back to the task-space actions that ask for them
        (:func:`marl_arms.control.task_space.task_actions`), each arm's scaled down, direction kept, where that leaves
        [-1, 1].

        Args:
            q: Joint angles now, joint first. Shape: (7, 2, N).
            current: The distances at ``q``.
            actions: Validated actions. Shape: (N, 2, 7).
            margin: Clearance to keep above D (m).
            fast_margin: The clearance to keep at full speed (m): the margin then grows from ``margin`` for an env
                whose arms stand still to ``fast_margin`` for one that asks for full speed on some joint
                (:func:`marl_arms.safety.safe_motion.speed_margin`); None: ``margin`` at every speed.
            obstacles: See :meth:`filter_actions`.

        Returns:
            ``(actions (N, 2, 7), changed (N,))``: rows the filter left alone hold the input actions.
        """
        m = self.action_map
        if fast_margin is not None:
            if m.config.action_mode == "absolute":
                raise ValueError("fast_margin scales the margin with the speed asked for, and absolute actions are "
                                 "positions: use action_mode 'delta' or 'task', or fast_margin=None")
            margin = speed_margin(actions, margin, fast_margin)
        if not m.task_mode:
            safe, _, changed = self.filter_actions(q, current, actions, margin, obstacles)
            return safe, changed
        matrix = m.task_matrix(q.permute(2, 1, 0))
        safe, _, changed = self.filter_actions(q, current, joint_step_of(matrix, actions, m.scale), margin, obstacles)
        back = task_actions(matrix, safe, m.scale)
        back = back / back.abs().amax(-1, keepdim=True).clamp_min(1.0)
        return torch.where(changed[:, None, None], back, actions), changed
