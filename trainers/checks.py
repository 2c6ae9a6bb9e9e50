"""Value checks of ``runner.algorithm`` settings, with errors that name the key, the value and what is allowed."""

from __future__ import annotations

import math
from typing import Any


def check_number(name: str, value: Any, strict: bool = False, note: str = "") -> None:
    """Raises ``ValueError`` unless ``value`` is a finite real number >= 0 (> 0 when ``strict``).

    Args:
        name: The key under ``runner.algorithm``.
        value: Its value.
        strict: Whether 0 is refused too.
        note: Text after the allowed range in the message (e.g. what 0 or null means).
    """
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (strict and value == 0):
        raise ValueError(f"runner.algorithm.{name} must be a finite number {'> 0' if strict else '>= 0'}{note}, "
                         f"got {value!r}")
