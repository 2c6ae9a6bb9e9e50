"""Evaluation metrics: millimetres, success and collision rates, and the paper's accuracy metric beside them.

The paper's "accuracy" (its Fig. 7) is the mean scalar product of the normalised radius vectors of the achieved and
the reference end-effector positions. We take the radius vector from the arm's shoulder (its base origin): a cosine
that stays near 1 for errors of several centimetres, so it is reported only for comparison.
"""

from __future__ import annotations

import math

import numpy as np

from marl_arms.backend import Array, namespace


def paper_accuracy(ee_pos: Array, target_pos: Array, base_origin: Array) -> Array:
    """Cosine between the radius vectors (from the shoulder) of the achieved and target positions.

    Args:
        ee_pos: Achieved end-effector positions (m). Shape: (..., 3).
        target_pos: Target positions (m). Shape: (..., 3).
        base_origin: The arm's shoulder position (m). Shape: broadcastable to (..., 3).

    Returns:
        The cosine per sample. Shape: (...,).
    """
    xp = namespace(ee_pos)
    a, b = ee_pos - base_origin, target_pos - base_origin
    return (a * b).sum(-1) / (xp.sqrt((a * a).sum(-1)) * xp.sqrt((b * b).sum(-1)) + 1e-12)


def summarise_errors(errors_m: np.ndarray, prefix: str = "pos_error_mm") -> dict[str, float]:
    """Mean, median, p95 of position errors in mm and success rates within 1, 5 and 10 mm.

    Args:
        errors_m: Position errors in metres. Shape: (n,).
    """
    mm = np.asarray(errors_m) * 1000.0
    return {
        f"{prefix}_mean": float(mm.mean()),
        f"{prefix}_median": float(np.median(mm)),
        f"{prefix}_p95": float(np.percentile(mm, 95)),
        "success_rate_1mm": float((mm < 1.0).mean()),
        "success_rate_5mm": float((mm < 5.0).mean()),
        "success_rate_10mm": float((mm < 10.0).mean()),
    }


def bootstrap_mean_ci(values: np.ndarray, level: float = 0.95, resamples: int = 10_000, seed: int = 0
                      ) -> tuple[float, float]:
    """Percentile-bootstrap confidence interval of the mean of ``values`` over the evaluation episodes.

    A mean final error is dominated by its far-off tail (a few far-off episodes can hold most of it, see
    docs/results/reach.md, "Where the main job's mean error comes from"), so two runs' means differ by more than
    their medians suggest; this interval says by how much the episodes alone let a mean move. Pass per-episode
    *differences* of two controllers on the same seeded episodes for a paired interval.

    Args:
        values: One value per episode. Shape: (n,).
        level: Coverage of the interval, in (0, 1).
        resamples: Bootstrap resamples.
        seed: Seed of the resampling (the interval is reproducible).

    Returns:
        ``(low, high)``.
    """
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1 or len(x) == 0:
        raise ValueError(f"values must be a non-empty 1-D array, got shape {x.shape}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    rng = np.random.default_rng(seed)
    means = np.concatenate([x[rng.integers(0, len(x), (min(1000, resamples - k), len(x)))].mean(1)
                            for k in range(0, resamples, 1000)])
    tail = 100.0 * (1.0 - level) / 2.0
    return float(np.percentile(means, tail)), float(np.percentile(means, 100.0 - tail))


def binomial_upper_bound(events: int, trials: int, level: float = 0.95) -> float:
    """One-sided exact (Clopper-Pearson) upper confidence bound of a rate seen ``events`` times in ``trials``.

    A rare event's count is mostly noise: 0 contacts in 10,000 episodes still allows a rate of 0.03 % (the bound of
    issue 13's zero-contact target), and a policy that touches in 1 episode of 10,000 on average shows 0 in 37 % of
    such evaluations. The bound is the rate ``p`` at which ``events`` or fewer happen with probability ``1 - level``.

    Args:
        events: How often the event happened (an integer in [0, trials]).
        trials: How often it could have (an integer >= 1).
        level: Confidence, in (0, 1).

    Returns:
        The upper bound, in [0, 1] (1 when ``events == trials``).
    """
    for name, value in (("events", events), ("trials", trials)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"{name} must be an integer, got {value!r}")
    if trials < 1 or not 0 <= events <= trials:
        raise ValueError(f"need 0 <= events <= trials and trials >= 1, got events={events}, trials={trials}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    if events == trials:
        return 1.0

    def cdf(p: float) -> float:  # P(X <= events) for X ~ Binomial(trials, p), summed in logs
        log_p, log_q = math.log(p), math.log1p(-p)
        return sum(math.exp(math.lgamma(trials + 1) - math.lgamma(i + 1) - math.lgamma(trials - i + 1)
                            + i * log_p + (trials - i) * log_q) for i in range(events + 1))

    low, high = events / trials, 1.0
    for _ in range(100):  # the CDF falls with p: bisect for cdf(p) = 1 - level
        mid = 0.5 * (low + high)
        low, high = (mid, high) if mid > 0.0 and cdf(mid) > 1.0 - level else (low, mid)
    return high


def jsonable(value: object) -> object:
    """``value`` with NaN/inf replaced by None and numpy scalars by Python numbers (strict JSON)."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
