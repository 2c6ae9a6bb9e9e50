"""PPO with shield distillation: the policy learns to do by itself what the safety filter makes of its actions.

Shielded training (the main job: the safety filter in the loop, a penalty on the motion it takes away) leaves a
policy that is collision-free and accurate *behind* the filter, but touches the other arm in 2-3 % of its episodes on
its own: the penalty is a reward like any other, traded against accuracy. Shield distillation adds a supervised
signal (``class_name: trainers.ppo_shield:PPOShieldDistillation``), in the spirit of DAgger (Ross et al., 2011):

* **targets**: at every rollout step, the filter is asked what it would make of the actor's *mean* action (the
  deterministic policy that is deployed) at the current state (:meth:`marl_arms.rsl_rl_env.MultiAgentVecEnv.shield`,
  nothing is stepped; the env then steps the sampled action through the same filter as before). Where it changes the
  mean, the filtered action is stored as the row's target;
* **distillation**: after rsl-rl's PPO update, ``distill_epochs`` full-batch gradient steps on those rows only,
  minimising the mean squared distance between the actor's mean and its target, with an Adam of its own over the
  actor's parameters at PPO's current (adaptive) learning rate. A separate optimiser, because PPO's Adam covers the
  critic too and the distillation loss must not feed its moment estimates. The states are those the shielded policy
  visits, i.e. the deployed policy's own states once it has learnt the targets (DAgger's point).

Rows the filter leaves alone get no distillation loss: there the policy is PPO's alone. The clipped surrogate, GAE,
mini-batching and the runner stay rsl-rl's.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from marl_arms.safe_motion import check_safety_filter
from trainers.ppo import PPO, IndexSelectRolloutStorage, gather_rows

Shield = Callable[[torch.Tensor, float | None], tuple[torch.Tensor, torch.Tensor]]
"""``(actions (R, A), margin) -> (filtered actions (R, A), changed (R,))`` at the env's current state."""


def check_distillation(distill_epochs: int, shield_margin: float | None = None) -> None:
    """Raises ``ValueError`` naming a bad ``distill_epochs`` (an integer >= 0) or ``shield_margin`` (None or a
    number in [0, 0.1] m)."""
    if isinstance(distill_epochs, bool) or not isinstance(distill_epochs, int) or distill_epochs < 0:
        raise ValueError(f"runner.algorithm.distill_epochs must be an integer >= 0 (0: no distillation), "
                         f"got {distill_epochs!r}")
    if shield_margin is not None:
        try:
            check_safety_filter(shield_margin)
        except ValueError as exc:
            raise ValueError(f"runner.algorithm.shield_margin: {exc} (or null: the filter's own)") from None


class ShieldRolloutStorage(IndexSelectRolloutStorage):
    """The rollout plus each row's shield target and whether the filter changed it. Shapes: (T, N, A), (T, N)."""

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
        """The observations and targets of the rows the filter changed. Shapes: (R, ...), (R, A)."""
        idx = torch.nonzero(self.shielded.flatten()).flatten()
        return (gather_rows(self.observations.flatten(0, 1), idx),
                self.shield_targets.flatten(0, 1).index_select(0, idx))


class PPOShieldDistillation(PPO):
    """rsl-rl's PPO plus shield distillation (see the module docstring).

    Args:
        actor, critic, storage: As rsl-rl's ``PPO``.
        distill_epochs: Gradient steps per iteration on the rows the filter changed (0: plain PPO, the targets are
            still recorded and counted).
        shield_margin: Clearance above D the targets keep (m); None: the in-the-loop filter's margin. A larger one
            teaches the policy a buffer that its own imitation error cannot use up.
        **kwargs: rsl-rl ``PPO`` arguments.
    """

    storage_class = ShieldRolloutStorage

    def __init__(self, actor, critic, storage, distill_epochs: int = 5, shield_margin: float | None = None,
                 **kwargs) -> None:
        check_distillation(distill_epochs, shield_margin)
        super().__init__(actor, critic, storage, **kwargs)
        self.distill_epochs, self.shield_margin = distill_epochs, shield_margin
        self.distill_optimizer = torch.optim.Adam(self._raw_actor.parameters(), lr=self.learning_rate)
        self.shield: Shield | None = None
        """Set by :meth:`construct_algorithm` to the env's ``shield``."""

    @staticmethod
    def check_config(spec: dict) -> None:
        """Checks the distillation settings of an ``algorithm`` config dict (when a train config is validated)."""
        check_distillation(spec.get("distill_epochs", 5), spec.get("shield_margin"))

    @staticmethod
    def construct_algorithm(obs: TensorDict, env: VecEnv, cfg: dict, device: str) -> PPOShieldDistillation:
        """rsl-rl's construction, then the env's ``shield`` wired in (it must have the filter in the loop).

        Raises:
            ValueError: when ``env`` has no ``shield`` or no safety filter in the loop.
        """
        if not hasattr(env, "shield") or getattr(getattr(env, "env", None), "safety_filter_margin", None) is None:
            raise ValueError("trainers.ppo_shield:PPOShieldDistillation needs the safety filter in the training loop "
                             "(train_safety_filter: true, joint-space actions)")
        alg = PPO.construct_algorithm(obs, env, cfg, device)
        alg.shield = env.shield
        return alg

    def act(self, obs: TensorDict) -> torch.Tensor:
        """rsl-rl's sampled action; beside it, the filter's answer to the actor's mean action."""
        actions = super().act(obs)
        with torch.no_grad():
            targets, changed = self.shield(self.actor.output_mean.detach(), self.shield_margin)
        self.transition.shield_targets, self.transition.shielded = targets.to(actions), changed.to(self.device)
        return actions

    def update(self) -> dict[str, float]:
        """rsl-rl's PPO update, then the distillation steps; adds ``distill`` (loss) and ``shielded_share``."""
        losses = super().update()
        losses["shielded_share"] = float(self.storage.shielded.float().mean())
        losses["distill"] = self._distill()
        return losses

    def _distill(self) -> float:
        """``distill_epochs`` Adam steps on the shielded rows; returns the first step's loss (0 when none)."""
        obs, targets = self.storage.shielded_rows()
        if len(targets) == 0 or self.distill_epochs == 0:
            return 0.0
        for group in self.distill_optimizer.param_groups:
            group["lr"] = self.learning_rate
        first = None
        for _ in range(self.distill_epochs):
            loss = (self._raw_actor(obs) - targets).pow(2).mean()  # uncompiled: R changes every iteration
            self.distill_optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self._raw_actor.parameters(), self.max_grad_norm)
            self.distill_optimizer.step()
            first = loss.item() if first is None else first
        return first

    def save(self) -> dict:
        saved = super().save()
        saved["distill_optimizer_state_dict"] = self.distill_optimizer.state_dict()
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        resumed = super().load(loaded_dict, load_cfg, strict)
        if "distill_optimizer_state_dict" in loaded_dict:
            self.distill_optimizer.load_state_dict(loaded_dict["distill_optimizer_state_dict"])
        return resumed
