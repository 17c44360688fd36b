"""Reward shaping shared by every task: one ``tolerance`` (after dm_control's ``rewards.tolerance``)."""

from __future__ import annotations

import math

_SIGMOIDS = ("gaussian", "linear", "reciprocal")


def tolerance(x: float, bounds: tuple[float, float] = (0.0, 0.0), margin: float = 0.0,
              sigmoid: str = "gaussian", value_at_margin: float = 0.1) -> float:
    """1 inside ``bounds``; outside, falls off with the distance to the nearest bound.

    At ``margin`` past a bound the value is ``value_at_margin``. ``margin = 0`` gives a step.
    """
    lower, upper = bounds
    if lower > upper:
        raise ValueError(f"tolerance bounds must satisfy lower <= upper, got {bounds}")
    if margin < 0:
        raise ValueError(f"tolerance margin must be >= 0, got {margin}")
    if sigmoid not in _SIGMOIDS:
        raise ValueError(f"tolerance sigmoid must be one of {_SIGMOIDS}, got {sigmoid!r}")
    if lower <= x <= upper:
        return 1.0
    if margin == 0.0:
        return 0.0
    d = (lower - x if x < lower else x - upper) / margin
    if sigmoid == "gaussian":
        scale = math.sqrt(-2.0 * math.log(value_at_margin))
        return math.exp(-0.5 * (d * scale) ** 2)
    if sigmoid == "linear":
        return max(0.0, 1.0 - d * (1.0 - value_at_margin))
    scale = 1.0 / value_at_margin - 1.0
    return 1.0 / (1.0 + d * scale)
