"""Array-namespace dispatch so that one function serves numpy arrays and torch tensors.

numpy in -> numpy out, torch in -> torch out. Only the handful of operations whose names differ between the two
libraries go through here; elementwise functions (``cos``, ``sin``, ``sqrt``, ``abs``, ``tanh``, ``arctan2``, ...)
share names and are reached as ``xp.<name>``.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np
import torch

Array = Any
"""A ``numpy.ndarray`` or a ``torch.Tensor``."""


def namespace(x: Array) -> ModuleType:
    """Returns ``torch`` for a tensor and ``numpy`` for anything else."""
    return torch if isinstance(x, torch.Tensor) else np


def as_like(value: Any, like: Array) -> Array:
    """Converts ``value`` (array-like) to the array type, dtype and device of ``like``."""
    if isinstance(like, torch.Tensor):
        return torch.as_tensor(value, dtype=like.dtype, device=like.device)
    return np.asarray(value, dtype=like.dtype)
