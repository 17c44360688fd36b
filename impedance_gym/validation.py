"""Constructor-argument checks shared by the env and every task: a clear ValueError naming the kwarg.

Numbers must be real numbers (``int``, ``float``, numpy scalars): ``True`` and numeric strings such as
``'200'`` are refused, not coerced, so a typo in a config file is an error and not a silent 1.0.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def check_choice(name: str, value: Any, allowed: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return value


def check_number(name: str, value: Any, *, low: float = 0.0, high: float | None = None, positive: bool = False,
                 above: float | None = None) -> float:  # fmt: skip
    """A finite real number >= ``low`` (> ``low`` if ``positive``; > ``above`` if given) and <= ``high``."""
    if not _is_real(value):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    bound_low = above if above is not None else low
    strict = positive or above is not None
    if not math.isfinite(v) or v < bound_low or (strict and v == bound_low) or (high is not None and v > high):
        left = f"({bound_low:g}" if strict else f"[{bound_low:g}"
        right = f"{high:g}]" if high is not None else "inf)"
        raise ValueError(f"{name} must be a finite number in {left}, {right}, got {value!r}")
    return v


def check_nonnegative(name: str, value: Any, *, positive: bool = False, upper: float | None = None) -> float:
    """A finite number >= 0 (> 0 if ``positive``) and, if given, <= ``upper``; else ValueError naming it."""
    return check_number(name, value, high=upper, positive=positive)


def check_range(name: str, value: Any, *, positive: bool = False, upper: float | None = None) -> tuple[float, float]:
    """A number, or a (low, high) pair sampled uniformly per reset; returned as (low, high)."""
    if _is_real(value) or isinstance(value, (bool, np.bool_, str)):
        v = check_number(name, value, positive=positive, high=upper)
        return v, v
    try:
        pair = list(value)
    except TypeError:
        raise ValueError(f"{name} must be a number or a (low, high) pair, got {value!r}") from None
    if len(pair) != 2:
        raise ValueError(f"{name} must be a number or a (low, high) pair, got {value!r}")
    low = check_number(f"{name}[0] (low)", pair[0], positive=positive, high=upper)
    high = check_number(f"{name}[1] (high)", pair[1], positive=positive, high=upper)
    if low > high:
        raise ValueError(f"{name} must satisfy low <= high, got {value!r}")
    return low, high


def check_vector(name: str, value: Any, size: int, *, upper: float | None = None) -> np.ndarray:
    """``size`` finite real numbers >= 0 (each <= ``upper`` if given); else ValueError naming it."""
    try:
        items = list(value)
    except TypeError:
        raise ValueError(f"{name} must be {size} numbers, got {value!r}") from None
    if len(items) != size or not all(_is_real(v) for v in items):
        raise ValueError(f"{name} must be {size} numbers, got {value!r}")
    v = np.asarray(items, dtype=float)
    if not np.all(np.isfinite(v)) or np.any(v < 0) or (upper is not None and np.any(v > upper)):
        allowed = f"in [0, {upper:g}]" if upper is not None else "finite and >= 0"
        raise ValueError(f"{name} must be {size} numbers {allowed}, got {value!r}")
    return v


def check_int(name: str, value: Any, *, low: int = 1, high: int | None = None) -> int:
    """An integer (not a bool) in [low, high]."""
    if not isinstance(value, (int, np.integer)) or isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if v < low or (high is not None and v > high):
        raise ValueError(f"{name} must be an integer in [{low}, {high if high is not None else 'inf'}], got {value!r}")
    return v
