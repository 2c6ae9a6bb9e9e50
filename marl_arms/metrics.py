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
