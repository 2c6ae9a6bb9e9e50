"""A linear schedule for PPO's entropy bonus (``runner.algorithm.entropy_coef_final``, ``entropy_decay_updates``).

A constant bonus trades the crossing task's exploration against the reach task's last millimetre: at 0.01 the reach
policy's action std stays near 0.3-0.4 instead of shrinking to 0.06, the failed tail gets shorter and the typical
episode less exact (docs/results/reach.md, "More exploration on the reach task"). The schedule starts at
``entropy_coef`` (rsl-rl's key), goes linearly to ``entropy_coef_final`` over ``entropy_decay_updates`` PPO updates,
and stays there. It counts
updates, not minutes, so a run stopped early by its time limit has followed the same schedule up to where it stopped.
"""

from __future__ import annotations

from trainers.checks import check_number


def linear_schedule(step: int, start: float, final: float, steps: int) -> float:
    """The value at ``step``: ``start`` at 0, ``final`` from ``steps`` on, linear in between."""
    if steps <= 0 or step >= steps:
        return final
    return start + (final - start) * step / steps


def check_entropy_schedule(entropy_coef: float, entropy_coef_final: float | None, entropy_decay_updates: int) -> None:
    """Raises ``ValueError`` naming a bad setting: ``entropy_coef_final`` None or a finite number >= 0, and with it
    ``entropy_decay_updates`` an integer >= 1 (without it, 0); ``entropy_coef`` a finite number >= 0."""
    check_number("entropy_coef", entropy_coef)
    if entropy_coef_final is not None:
        check_number("entropy_coef_final", entropy_coef_final)
    if isinstance(entropy_decay_updates, bool) or not isinstance(entropy_decay_updates, int):
        raise ValueError(f"runner.algorithm.entropy_decay_updates must be an integer, got {entropy_decay_updates!r}")
    if entropy_coef_final is None and entropy_decay_updates != 0:
        raise ValueError(f"runner.algorithm.entropy_decay_updates is {entropy_decay_updates} but entropy_coef_final "
                         "is null: set entropy_coef_final (the bonus to decay to) or leave entropy_decay_updates at 0")
    if entropy_coef_final is not None and entropy_decay_updates < 1:
        raise ValueError(f"runner.algorithm.entropy_decay_updates must be an integer >= 1 with entropy_coef_final "
                         f"set, got {entropy_decay_updates!r}")
