"""PPO-Lagrangian on rsl-rl-lib: a shared safety cost, a cost critic and a learned penalty weight λ.

MAPPO-Lagrangian (Gu et al., "Safe multi-agent reinforcement learning for multi-robot control", Artificial
Intelligence 2023) for this project's agent-row batches (``class_name: trainers.ppo_lagrangian:PPOLagrangian``):

* **cost**: every env-step's shared safety cost ``c_t`` (``extras["costs"]``, :mod:`marl_arms.envs.costs`: 1 when a
  distance is below D + ``cost_margin``, else 0), the same value for both agents of an env;
* **cost critic**: a copy of the critic made at construction (same inputs: the centralised state under MAPPO, the
  local observation under IPPO; same architecture and normaliser), regressed on the cost returns with rsl-rl's
  clipped value loss, over the same epochs and mini-batches, with its own Adam at the actor's learning rate;
* **cost advantage**: rsl-rl's own ``PPO.compute_returns`` (GAE, with the time-outs bootstrapped like the rewards)
  run on the cost buffers, so it is the same estimator as the reward's; centred, not scaled (as OmniSafe and SafePO
  do): when a batch holds almost no cost, scaling to unit variance would turn the cost critic's noise into a full-size
  advantage;
* **actor**: rsl-rl's clipped surrogate on ``(A − λ·A_c) / (1 + λ)``, standardised again over the batch. Without
  that last step the policy gradient shrinks as ``1 / (1 + λ)`` while the entropy bonus does not, so at a large λ the
  entropy bonus takes over, the action std grows and the policy stops learning the task (the run that showed it:
  docs/results/crossing-and-constrained-mappo.md, "Constrained MAPPO on the reach task"). Standardised, λ only weighs
  cost against reward;
* **λ ≥ 0**: dual ascent once per iteration, ``λ ← max(0, λ + lagrangian_lr · (J_c − cost_limit))``, with ``J_c``
  the mean cost of the episodes that ended during the rollout (steps near contact per episode), optionally capped at
  ``lagrangian_max`` (OmniSafe's ``lagrangian_upper_bound``). Why a cap: the dual ascent sees the *stochastic*
  training policy, whose exploration noise keeps its near-contact steps above a tight limit that the deterministic
  policy may already meet, so λ rises all run and the reward's share of the standardised advantage falls to
  ``1 / (1 + λ)``, at the cost of accuracy (the runs with and without a cap: the same page).

Why ``lagrangian_lr`` is large (0.05 by default): the published rates (1e-7 to 1e-5 with λ₀ 0.78) leave λ
practically constant over a run, i.e. a fixed penalty. At 0.05, an episode cost 10 above the limit raises λ by 0.5
per iteration, and λ falls back towards 0 within tens of iterations once the episodes are safe.
"""

from __future__ import annotations

import copy
import inspect
from types import SimpleNamespace

import torch
import torch.nn as nn
from rsl_rl.algorithms import PPO as RslRlPPO
from rsl_rl.utils import compile_model
from tensordict import TensorDict

from trainers.checks import check_number
from trainers.ppo import PPO, IndexSelectRolloutStorage


def check_lagrangian(cost_limit: float, lagrangian_init: float, lagrangian_lr: float,
                     lagrangian_max: float | None = None) -> None:
    """Raises ``ValueError`` naming a bad value: ``cost_limit``, ``lagrangian_init`` >= 0; ``lagrangian_lr`` > 0;
    ``lagrangian_max`` None or >= ``lagrangian_init`` (and > 0)."""
    checks = [("cost_limit", cost_limit, False), ("lagrangian_init", lagrangian_init, False),
              ("lagrangian_lr", lagrangian_lr, True)]
    if lagrangian_max is not None:
        checks.append(("lagrangian_max", lagrangian_max, True))
    for name, value, strict in checks:
        check_number(name, value, strict, " or null (no cap)" if name == "lagrangian_max" else "")
    if lagrangian_max is not None and lagrangian_max < lagrangian_init:
        raise ValueError(f"runner.algorithm.lagrangian_max must be >= lagrangian_init ({lagrangian_init!r}) or null, "
                         f"got {lagrangian_max!r}")


def dual_ascent(lagrangian: float, episode_cost: float, cost_limit: float, lr: float,
                upper: float | None = None) -> float:
    """One projected gradient step on λ: ``max(0, λ + lr · (J_c − limit))``, at most ``upper`` when given."""
    step = max(0.0, lagrangian + lr * (episode_cost - cost_limit))
    return step if upper is None else min(step, upper)


class CostRolloutStorage(IndexSelectRolloutStorage):
    """The rollout plus per-step costs, cost values, cost returns and cost advantages. Shapes: (T, N, 1)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        shape = (self.num_transitions_per_env, self.num_envs, 1)
        self.costs, self.cost_values, self.cost_returns, self.cost_advantages = (
            torch.zeros(shape, device=self.device) for _ in range(4))

    def add_transition(self, transition) -> None:
        """Stores ``transition.costs`` (N,) and ``transition.cost_values`` (N, 1) beside rsl-rl's fields."""
        if self.step < self.num_transitions_per_env:
            self.costs[self.step].copy_(transition.costs.view(-1, 1))
            self.cost_values[self.step].copy_(transition.cost_values)
        super().add_transition(transition)

    def flat_fields(self) -> dict:
        return {**super().flat_fields(), "cost_values": self.cost_values.flatten(0, 1),
                "cost_returns": self.cost_returns.flatten(0, 1)}

    def make_batch(self, fields: dict):
        extra = {name: fields.pop(name) for name in ("cost_values", "cost_returns")}
        batch = super().make_batch(fields)
        batch.cost_values, batch.cost_returns = extra["cost_values"], extra["cost_returns"]
        return batch


class PPOLagrangian(PPO):
    """rsl-rl's PPO with a cost critic and a learned λ (see the module docstring).

    Args:
        actor, critic, storage: As rsl-rl's ``PPO`` (the cost critic is a copy of ``critic``).
        cost_limit: Allowed mean cost per episode (near-contact steps), ``d`` of the dual ascent.
        lagrangian_init: λ at the start of training.
        lagrangian_lr: Step size of the dual ascent on λ.
        lagrangian_max: Upper bound of λ (None: no bound).
        cost_value_loss_coef: Weight of the cost critic's value loss.
        **kwargs: rsl-rl ``PPO`` arguments.
    """

    storage_class = CostRolloutStorage

    def __init__(self, actor, critic, storage, cost_limit: float = 1.0, lagrangian_init: float = 0.0,
                 lagrangian_lr: float = 0.05, lagrangian_max: float | None = None, cost_value_loss_coef: float = 1.0,
                 **kwargs) -> None:
        check_lagrangian(cost_limit, lagrangian_init, lagrangian_lr, lagrangian_max)
        super().__init__(actor, critic, storage, **kwargs)
        self.cost_limit, self.lagrangian_lr, self.cost_value_loss_coef = cost_limit, lagrangian_lr, cost_value_loss_coef
        self.lagrangian, self.lagrangian_max = float(lagrangian_init), lagrangian_max
        self._raw_cost_critic = copy.deepcopy(self._raw_critic).to(self.device)
        self.cost_critic = self._raw_cost_critic
        self.cost_optimizer = torch.optim.Adam(self._raw_cost_critic.parameters(), lr=self.learning_rate)
        self._episode_cost = torch.zeros(storage.num_envs, device=self.device)
        self._finished_costs: list[torch.Tensor] = []
        self.last_episode_cost = float("nan")
        """Mean cost of the episodes that ended in the last rollout (nan when none did)."""

    @staticmethod
    def check_config(spec: dict) -> None:
        """Checks the λ settings of an ``algorithm`` config dict (called when a train config is validated)."""
        PPO.check_config(spec)
        params = inspect.signature(PPOLagrangian.__init__).parameters
        check_lagrangian(*(spec.get(k, params[k].default)
                           for k in ("cost_limit", "lagrangian_init", "lagrangian_lr", "lagrangian_max")))

    def act(self, obs: TensorDict) -> torch.Tensor:
        actions = super().act(obs)
        self.transition.cost_values = self.cost_critic(obs).detach()
        return actions

    def process_env_step(self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        """Records the step's costs (time-outs bootstrapped like the rewards) and the episode costs, then rsl-rl's."""
        costs = extras["costs"].to(self.device).float()
        self._episode_cost += costs
        done = dones.to(self.device).bool()
        self._finished_costs.append(self._episode_cost[done].clone())
        self._episode_cost[done] = 0.0
        if "time_outs" in extras:
            costs = costs + self.gamma * self.transition.cost_values.squeeze(1) * extras["time_outs"].to(self.device)
        self.transition.costs = costs
        super().process_env_step(obs, rewards, dones, extras)

    def compute_returns(self, obs: TensorDict) -> None:
        """rsl-rl's GAE for the rewards and, with the same code, for the costs; λ's step; the combined advantage."""
        super().compute_returns(obs)
        st = self.storage
        view = SimpleNamespace(
            storage=SimpleNamespace(num_transitions_per_env=st.num_transitions_per_env, rewards=st.costs,
                                    values=st.cost_values, dones=st.dones, returns=st.cost_returns, advantages=None),
            critic=self.cost_critic, gamma=self.gamma, lam=self.lam, normalize_advantage_per_mini_batch=True)
        RslRlPPO.compute_returns(view, obs)  # type: ignore[arg-type]  # True: it leaves the scaling to us
        st.cost_advantages = view.storage.advantages - view.storage.advantages.mean()
        finished = torch.cat(self._finished_costs) if self._finished_costs else torch.zeros(0)
        self._finished_costs.clear()
        if len(finished):
            self.last_episode_cost = float(finished.mean())
            self.lagrangian = dual_ascent(self.lagrangian, self.last_episode_cost, self.cost_limit, self.lagrangian_lr,
                                          self.lagrangian_max)
        combined = (st.advantages - self.lagrangian * st.cost_advantages) / (1.0 + self.lagrangian)
        st.advantages = (combined - combined.mean()) / (combined.std() + 1e-8)

    def update(self) -> dict[str, float]:
        """rsl-rl's update of actor and critic, then the cost critic's epochs; adds the cost figures to the losses."""
        losses = super().update()
        losses["cost_value"] = self._update_cost_critic()
        return losses

    def _update_cost_critic(self) -> float:
        """Clipped value regression of the cost critic on the cost returns; returns the mean loss."""
        for group in self.cost_optimizer.param_groups:
            group["lr"] = self.learning_rate
        total, count = 0.0, 0
        for batch in self.storage.mini_batch_generator(self.num_mini_batches, self.num_learning_epochs):
            with torch.amp.autocast(device_type=torch.device(self.device).type, enabled=self.use_mixed_precision,
                                    dtype=torch.bfloat16):
                values = self.cost_critic(batch.observations)
                clipped = batch.cost_values + (values - batch.cost_values).clamp(-self.clip_param, self.clip_param)
                loss = torch.max((values - batch.cost_returns).pow(2), (clipped - batch.cost_returns).pow(2)).mean()
            self.cost_optimizer.zero_grad()
            (self.cost_value_loss_coef * loss).backward()
            nn.utils.clip_grad_norm_(self._raw_cost_critic.parameters(), self.max_grad_norm)
            self.cost_optimizer.step()
            total, count = total + loss.item(), count + 1
        self._raw_cost_critic.update_normalization(self.storage.observations.flatten(0, 1))
        return total / max(count, 1)

    def compile(self, mode: str | None = None) -> None:
        """rsl-rl's ``torch.compile`` of actor and critic, and of the cost critic."""
        super().compile(mode)
        self.cost_critic = compile_model(self._raw_cost_critic, mode)

    def train_mode(self) -> None:
        super().train_mode()
        self.cost_critic.train()

    def eval_mode(self) -> None:
        super().eval_mode()
        self.cost_critic.eval()

    def save(self) -> dict:
        saved = super().save()
        saved.update(cost_critic_state_dict=self._raw_cost_critic.state_dict(),
                     cost_optimizer_state_dict=self.cost_optimizer.state_dict(), lagrangian=self.lagrangian)
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        resumed = super().load(loaded_dict, load_cfg, strict)
        if "cost_critic_state_dict" in loaded_dict:
            self._raw_cost_critic.load_state_dict(loaded_dict["cost_critic_state_dict"], strict=strict)
            self.cost_optimizer.load_state_dict(loaded_dict["cost_optimizer_state_dict"])
            self.lagrangian = float(loaded_dict["lagrangian"])
        return resumed
