"""PPO with shield distillation: the policy learns to do by itself what the safety filter makes of its actions.

Training with the safety filter in the loop (the batched env passes every step's actions through it, and
``safety_filter.weight`` penalises the motion it takes away) leaves a policy that is collision-free and accurate
*behind* the filter, but that still touches the other arm on its own (docs/results/shield-distillation.md): the
penalty is a reward like any other, traded against accuracy. Shield distillation adds a supervised
signal (``class_name: trainers.ppo_shield:PPOShieldDistillation``), in the spirit of DAgger (Ross et al., 2011):

* **shield targets**: at every rollout step, the safety filter is asked what it would make of the actor's *mean*
  action (the deterministic policy that is deployed) at the current state
  (:meth:`trainers.rsl_rl_env.MultiAgentVecEnv.shield`, nothing is stepped; the env then steps the sampled action
  through the safety filter in the loop as before), asked to keep ``shield_margin`` above D (growing to
  ``shield_margin_fast`` at full speed; None: the loop's ``safety_filter.margin``). Where it changes the mean, the
  filtered action is stored as the row's shield target (with task-space actions, the task-space action that asks for
  the filter's joint step);
* **distillation**: rsl-rl's PPO loss plus ``distill_coef`` times the mean, over all rows of the rollout, of the
  squared distance between the actor's mean and the shield target (zero on the rows the filter leaves alone). rsl-rl's
  ``PPO.update`` has no hook for an extra loss term, so the term's gradient is added just before each of its
  optimiser steps (a ``torch.optim`` step pre-hook), on all rows of the rollout with a shield target at once (they
  are few: the expectation of the mini-batch's share), and the actor's combined gradient is clipped again to
  ``max_grad_norm``. Thus PPO's own Adam takes one step on the sum. A separate optimiser for the term is what *not*
  to do: Adam's steps have the learning rate's size whatever the gradient's, so a few steps per iteration on a few
  hundred rows jerk the whole policy (it kept the contacts down and lost the accuracy: docs/not-adopted.md).
  The states are those the policy visits behind the safety filter in the loop, i.e. the deployed policy's own
  states once it has learnt the targets (DAgger's point).

Rows the filter leaves alone get no distillation loss: there the policy is PPO's alone. The clipped surrogate, GAE,
mini-batching and the runner stay rsl-rl's.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from marl_arms.safety.safe_motion import check_safety_filter
from trainers.checks import check_number
from trainers.ppo import PPO, IndexSelectRolloutStorage, gather_rows

Shield = Callable[[torch.Tensor, float | None, float | None], tuple[torch.Tensor, torch.Tensor]]
"""``(actions (R, A), margin, fast margin) -> (filtered actions (R, A), changed (R,))`` at the env's current
state."""


def check_distillation(distill_coef: float, shield_margin: float | None = None,
                       shield_margin_fast: float | None = None) -> None:
    """Raises ``ValueError`` naming a bad ``distill_coef`` (a finite number >= 0), ``shield_margin`` or
    ``shield_margin_fast`` (each None or a number in [0, 0.1] m)."""
    check_number("distill_coef", distill_coef, note=" (0: no distillation)")
    for name, value in (("shield_margin", shield_margin), ("shield_margin_fast", shield_margin_fast)):
        if value is not None:
            try:
                check_safety_filter(value)
            except ValueError as exc:
                raise ValueError(f"runner.algorithm.{name}: {exc} (or null: "
                                 + ("the filter's own)" if name == "shield_margin" else "shield_margin at every speed)")
                                 ) from None


class ShieldRolloutStorage(IndexSelectRolloutStorage):
    """The rollout plus each row's shield target and whether it has one (``shielded``). Shapes: (T, N, A), (T, N)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.shield_targets = torch.zeros(self.num_transitions_per_env, self.num_envs, *self.actions_shape,
                                          device=self.device)
        self.shielded = torch.zeros(self.num_transitions_per_env, self.num_envs, dtype=torch.bool, device=self.device)

    def add_transition(self, transition) -> None:
        """Stores ``transition.shield_targets`` (N, A) and ``transition.shielded`` (N,) beside rsl-rl's fields."""
        if self.step < self.num_transitions_per_env:
            self.shield_targets[self.step].copy_(transition.shield_targets)
            self.shielded[self.step].copy_(transition.shielded)
        super().add_transition(transition)

    def shielded_rows(self) -> tuple[TensorDict, torch.Tensor]:
        """The observations and shield targets of the rows with a shield target. Shapes: (R, ...), (R, A)."""
        idx = torch.nonzero(self.shielded.flatten()).flatten()
        return (gather_rows(self.observations.flatten(0, 1), idx),
                self.shield_targets.flatten(0, 1).index_select(0, idx))


class PPOShieldDistillation(PPO):
    """rsl-rl's PPO plus shield distillation (see the module docstring).

    Args:
        actor, critic, storage: As rsl-rl's ``PPO``.
        distill_coef: Weight of the distillation term in the PPO loss (0: plain PPO; the targets are still recorded
            and the term reported).
        shield_margin: Clearance above D the shield targets keep (m); None: ``safety_filter.margin``, the margin of
            the safety filter in the loop. A larger one teaches the policy a buffer that its own imitation error
            cannot use up.
        shield_margin_fast: Clearance above D the shield targets keep when the actor's mean action asks for full
            speed (m):
            the margin then grows linearly from ``shield_margin`` at rest
            (:func:`marl_arms.safety.safe_motion.speed_margin`), so the buffer is widest where a step sweeps the links
            farthest and narrow where the arms settle at close targets. None (default): ``shield_margin`` at every
            speed.
        **kwargs: rsl-rl ``PPO`` arguments.
    """

    storage_class = ShieldRolloutStorage
    needs_training_filter = True
    """Tells :class:`trainers.config.TrainConfig` to refuse a config without the safety filter in the loop."""

    def __init__(self, actor, critic, storage, distill_coef: float = 1000.0, shield_margin: float | None = None,
                 shield_margin_fast: float | None = None, **kwargs) -> None:
        check_distillation(distill_coef, shield_margin, shield_margin_fast)
        super().__init__(actor, critic, storage, **kwargs)
        self.distill_coef, self.shield_margin, self.shield_margin_fast = distill_coef, shield_margin, shield_margin_fast
        self.shield: Shield | None = None
        """Set by :meth:`construct_algorithm` to the env's ``shield``."""
        self._rows: tuple[TensorDict, torch.Tensor] | None = None  # shielded rows, during an update
        self._distill_losses: list[float] = []
        self.optimizer.register_step_pre_hook(lambda *_: self._add_distillation_gradient())

    @staticmethod
    def check_config(spec: dict) -> None:
        """Checks the distillation settings of an ``algorithm`` config dict (when a train config is validated)."""
        PPO.check_config(spec)
        check_distillation(spec.get("distill_coef", 1000.0), spec.get("shield_margin"), spec.get("shield_margin_fast"))

    @staticmethod
    def construct_algorithm(obs: TensorDict, env: VecEnv, cfg: dict, device: str) -> PPOShieldDistillation:
        """rsl-rl's construction, then the env's ``shield`` wired in (it must have the filter in the loop).

        Raises:
            ValueError: when ``env`` has no ``shield`` or no safety filter in the loop.
        """
        if not hasattr(env, "shield") or getattr(getattr(env, "env", None), "safety_filter_margin", None) is None:
            raise ValueError("trainers.ppo_shield:PPOShieldDistillation needs the safety filter in the training loop "
                             "(safety_filter.in_loop: true)")
        alg = PPO.construct_algorithm(obs, env, cfg, device)
        alg.shield = env.shield
        return alg

    def act(self, obs: TensorDict) -> torch.Tensor:
        """rsl-rl's sampled action; beside it, the shield target: the safety filter's answer to the actor's mean
        action."""
        actions = super().act(obs)
        with torch.no_grad():
            mean = self.actor.output_mean.detach()
            targets, changed = self.shield(mean, self.shield_margin, self.shield_margin_fast)
        self.transition.shield_targets, self.transition.shielded = targets.to(actions), changed.to(self.device)
        return actions

    def distillation_loss(self, obs: TensorDict, targets: torch.Tensor) -> torch.Tensor:
        """The term: the squared distance of the rows with a shield target to their targets (mean over joints),
        summed and divided by the rollout's row count, i.e. the mean over all rows with zeros where the filter did
        nothing. Shapes: targets (R, A); scalar."""
        rows = self.storage.num_envs * self.storage.num_transitions_per_env
        return (self._raw_actor(obs) - targets).pow(2).mean(-1).sum() / rows

    def _add_distillation_gradient(self) -> None:
        """Before each of PPO's optimiser steps in an update: the term's gradient added to the actor's, clipped."""
        if self._rows is None or self.distill_coef == 0.0:
            return
        with torch.enable_grad():
            loss = self.distillation_loss(*self._rows)
            (self.distill_coef * loss).backward()
        torch.nn.utils.clip_grad_norm_(self._raw_actor.parameters(), self.max_grad_norm)
        self._distill_losses.append(loss.item())

    def update(self) -> dict[str, float]:
        """rsl-rl's PPO update with the distillation term; adds ``distill`` (its mean) and ``shielded_share`` (the
        share of rows with a shield target)."""
        obs, targets = self.storage.shielded_rows()
        self._rows = (obs, targets) if len(targets) else None
        self._distill_losses.clear()
        try:
            losses = super().update()
        finally:
            self._rows = None
        losses["shielded_share"] = float(self.storage.shielded.float().mean())
        losses["distill"] = sum(self._distill_losses) / len(self._distill_losses) if self._distill_losses else 0.0
        return losses
