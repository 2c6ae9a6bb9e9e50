"""Residual control: a learned policy's action added to a classical controller's (residual policy learning).

A residual controller sends ``clip(base(obs, state) + scale · residual(obs, state), -1, 1)``: the classical
controller does what it does well (the resolved-rate tracker of :mod:`marl_arms.control.tracker` follows a smooth
trajectory closely, docs/results/task-space-pose-tracking.md), and the learned residual only has to correct where it
fails (near the other arm, near a joint limit). This is residual policy learning (Silver et al., "Residual Policy
Learning", 2018; Johannink et al., "Residual Reinforcement Learning for Robot Control", ICRA 2019). ``scale`` bounds
the residual's share of the action: at 0.5 a residual of 1 moves a joint half as fast as the speed limit allows, and
an imprecise residual costs half the error it would cost alone.

The same composition serves training (:class:`trainers.rsl_rl_env.ResidualVecEnv` adds the base action of each
env's current state before the batched env steps) and evaluation (:func:`residual_controller` around the trained
actor), so the policy is deployed exactly as it was trained. The base controllers are those of
:data:`RESIDUAL_BASES`; each must be called once per env step, in order (the tracker remembers the last target).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from marl_arms.config import EnvConfig
from marl_arms.control.tracker import resolved_rate_tracker
from marl_arms.evaluation.episodes import Controller
from marl_arms.retired import check_retired_residual_base

RESIDUAL_BASES: dict[str, Callable[[EnvConfig], Controller]] = {"tracker": resolved_rate_tracker}
"""Classical controllers a residual policy can sit on, by name: ``tracker``
(:func:`marl_arms.control.tracker.resolved_rate_tracker`, resolved-rate control with feed-forward and joint-limit
weights; on a static target, proportional control towards it)."""


def check_residual(base: str | None, scale: float) -> None:
    """Raises ``ValueError`` naming a bad residual setting: ``base`` None or one of :data:`RESIDUAL_BASES`,
    ``scale`` a finite number > 0."""
    check_retired_residual_base(base)
    if base is not None and base not in RESIDUAL_BASES:
        raise ValueError(f"residual.base must be one of {list(RESIDUAL_BASES)} (or residual: null), got {base!r}")
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale <= 0:
        raise ValueError(f"residual.scale must be a finite number > 0, got {scale!r}")


def base_controller(base: str, config: EnvConfig) -> Controller:
    """A fresh base controller ``base`` for ``config``'s env (its own memory: one per stream of episodes)."""
    if base not in RESIDUAL_BASES:
        raise ValueError(f"residual.base must be one of {list(RESIDUAL_BASES)}, got {base!r}")
    return RESIDUAL_BASES[base](config)


def combine(base_actions: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """``clip(base + scale · residual, -1, 1)``. Shapes: (E, 2, 7) each -> (E, 2, 7)."""
    return np.clip(base_actions + scale * residual, -1.0, 1.0)


def residual_controller(base: Controller, residual: Controller, scale: float) -> Controller:
    """The controller that sends ``base``'s action plus ``scale`` times ``residual``'s (module docstring).

    Args:
        base: The classical controller (called once per step).
        residual: The learned policy, ``residual(obs, state) -> (E, 2, 7)``.
        scale: Weight of the residual action (> 0).

    Returns:
        ``controller(obs (E, 2, O), state (E, S)) -> actions (E, 2, 7)``, in [-1, 1].
    """
    check_residual(None, scale)

    def controller(obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        return combine(np.asarray(base(obs, state)), np.asarray(residual(obs, state)), scale)

    return controller
