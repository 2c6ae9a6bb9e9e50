"""rsl-rl-lib's ``PPO`` with a faster mini-batch gather on CPU (``class_name: trainers.ppo:PPO``).

Why a subclass: rsl-rl 5.5's ``RolloutStorage.mini_batch_generator`` gathers every mini-batch with advanced indexing
(``tensor[idx]``, ``aten::index``), which on CPU is several times slower than ``index_select`` for the same rows, and
an update gathers ``num_learning_epochs × num_mini_batches`` mini-batches of every rollout tensor, a sizeable share of
a CPU update (the profile and timings: docs/results/learning-throughput.md). :class:`IndexSelectRolloutStorage`
draws the same permutation from the same generator and yields the same rows in the same order, so the update is
unchanged (a test checks it equal to rsl-rl's to the last bit); the clipped surrogate, GAE, the adaptive learning
rate and the runner stay rsl-rl's.

The other CPU levers need no code here: ``use_mixed_precision`` (rsl-rl's bf16 autocast of the update, fp32 master
weights, optimiser state and normalisers) and the runner's ``torch_compile_mode`` are rsl-rl config keys.
"""

from __future__ import annotations

from collections.abc import Generator

import torch
from rsl_rl.algorithms import PPO as RslRlPPO
from rsl_rl.models import MLPModel
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from trainers.checks import check_number


def gather_rows(value: torch.Tensor | TensorDict | tuple, idx: torch.Tensor) -> torch.Tensor | TensorDict | tuple:
    """Rows ``idx`` of a tensor, of every leaf of a TensorDict, or of each tensor of a tuple (``index_select``).

    Args:
        value: Flat rollout data. Shape: (B, ...).
        idx: Row indices. Shape: (b,).

    Returns:
        The same structure with ``b`` rows.
    """
    if isinstance(value, tuple):
        return tuple(gather_rows(v, idx) for v in value)
    if isinstance(value, TensorDict):
        return value.apply(lambda v: v.index_select(0, idx), batch_size=[len(idx)])
    return value.index_select(0, idx)


class IndexSelectRolloutStorage(RolloutStorage):
    """``RolloutStorage`` whose feedforward mini-batches are gathered with ``index_select``."""

    @classmethod
    def like(cls, storage: RolloutStorage) -> IndexSelectRolloutStorage:
        """A fresh storage with the buffers (shapes, dtypes, device) of ``storage``."""
        return cls(storage.training_type, storage.num_envs, storage.num_transitions_per_env, storage.observations[0],
                   storage.actions_shape, storage.device)

    def flat_fields(self) -> dict[str, torch.Tensor | TensorDict | tuple]:
        """The rollout flattened over (step, row), keyed by ``RolloutStorage.Batch`` argument. Shape: (T·N, ...)."""
        return {"observations": self.observations.flatten(0, 1), "actions": self.actions.flatten(0, 1),
                "values": self.values.flatten(0, 1), "advantages": self.advantages.flatten(0, 1),
                "returns": self.returns.flatten(0, 1), "old_actions_log_prob": self.actions_log_prob.flatten(0, 1),
                "old_distribution_params": tuple(p.flatten(0, 1) for p in self.distribution_params)}

    def make_batch(self, fields: dict) -> RolloutStorage.Batch:
        """A mini-batch from gathered :meth:`flat_fields` (subclasses attach their extra fields here)."""
        return RolloutStorage.Batch(**fields)

    def mini_batch_generator(self, num_mini_batches: int, num_epochs: int = 8) -> Generator[RolloutStorage.Batch]:
        """Shuffled flat mini-batches: the rows and order of rsl-rl's generator, gathered with ``index_select``."""
        if self.training_type != "rl":
            raise ValueError("This function is only available for reinforcement learning training.")
        batch_size = self.num_envs * self.num_transitions_per_env
        if not 1 <= num_mini_batches <= batch_size:
            raise ValueError(f"num_mini_batches must be between 1 and the rollout batch size {batch_size}, "
                             f"got {num_mini_batches}")
        indices = torch.randperm(batch_size, requires_grad=False, device=self.device)
        flat = self.flat_fields()
        for _ in range(num_epochs):
            for i in range(num_mini_batches):
                idx = indices[i * batch_size // num_mini_batches:(i + 1) * batch_size // num_mini_batches]
                yield self.make_batch({name: gather_rows(value, idx) for name, value in flat.items()})


class PPO(RslRlPPO):
    """rsl-rl's ``PPO`` on an :class:`IndexSelectRolloutStorage`.

    Args:
        actor, critic, storage: As rsl-rl's ``PPO``.
        **kwargs: rsl-rl ``PPO`` arguments.
    """

    storage_class: type[IndexSelectRolloutStorage] = IndexSelectRolloutStorage
    """The storage the algorithm re-creates from the one rsl-rl's ``construct_algorithm`` hands it."""

    def __init__(self, actor: MLPModel, critic: MLPModel, storage: RolloutStorage, **kwargs) -> None:
        check_number("entropy_coef", kwargs.get("entropy_coef", 0.01))
        super().__init__(actor, critic, self.storage_class.like(storage), **kwargs)

    @staticmethod
    def check_config(spec: dict) -> None:
        """Checks the ``entropy_coef`` of an ``algorithm`` config dict (when a train config is validated)."""
        check_number("entropy_coef", spec.get("entropy_coef", 0.01))
