"""Aggregate statistics over seeds with ``rliable`` (Agarwal et al. 2021): IQM, 95 % stratified bootstrap
intervals, probability of improvement.

``import_rliable()`` returns rliable's ``library`` and ``metrics`` modules. rliable 1.2 (the current release)
needs ``arch < 8`` (arch 8 renamed the bootstrap's ``random_state`` to ``seed``), and arch 7.x imports pandas'
private ``deprecate_kwarg`` with its pre-3.0 signature ``(old_arg_name, new_arg_name)``; pandas 3 added a
leading warning class. Under pandas >= 3 the import goes through a wrapper that supplies the class
(``FutureWarning``, what pandas 2 used); nothing else of pandas or arch is touched, and arch's bootstrap, which
is all rliable uses, does not go through that decorator.

Scores: a ``dict`` mapping an algorithm (here an action mode) to an array of shape (runs, tasks) -- one row
per training seed, one column per task x held-out stiffness -- of success rates in [0, 1] (or any score).
"""

from __future__ import annotations

import contextlib
import functools
import warnings
from typing import Any

import numpy as np

REPS = 2000  # bootstrap resamples
CONFIDENCE = 0.95


def import_rliable():
    import pandas.util._decorators as decorators

    original = decorators.deprecate_kwarg
    if int(__import__("pandas").__version__.split(".")[0]) >= 3 and "klass" in original.__code__.co_varnames:

        @functools.wraps(original)
        def deprecate_kwarg(*args, **kwargs):
            if args and isinstance(args[0], str):  # the pandas 2 signature (arch 7.x)
                args = (FutureWarning, *args)
            return original(*args, **kwargs)

        decorators.deprecate_kwarg = deprecate_kwarg
        try:
            from rliable import library, metrics
        finally:
            decorators.deprecate_kwarg = original
    else:
        from rliable import library, metrics
    return library, metrics


@contextlib.contextmanager
def _seeded_global_rng(seed: int):
    """rliable 1.2's StratifiedBootstrap draws its resampling indices from NumPy's *global* RNG
    (``np.random.choice`` in ``update_indices``) and ignores the ``random_state`` it is given, so without this the
    intervals change from call to call. Seeds the global RNG for the call and restores its state after."""
    state = np.random.get_state()  # noqa: NPY002 (rliable's own RNG is the legacy global one)
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def interval_estimates(scores: dict[str, np.ndarray], seed: int = 0, reps: int = REPS) -> dict[str, dict[str, Any]]:
    """IQM and mean with 95 % stratified bootstrap intervals per algorithm: ``{algo: {"iqm": (point, low,
    high), "mean": (...)}}``."""
    rly, metrics = import_rliable()

    def aggregate(x):
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    with warnings.catch_warnings(), _seeded_global_rng(seed):  # arch 7: "random_state is deprecated"
        warnings.simplefilter("ignore", FutureWarning)
        points, intervals = rly.get_interval_estimates(
            {k: np.asarray(v, dtype=float) for k, v in scores.items()}, aggregate, reps=reps,
            confidence_interval_size=CONFIDENCE, random_state=np.random.RandomState(seed))
    return {k: {"iqm": (float(points[k][0]), float(intervals[k][0, 0]), float(intervals[k][1, 0])),
                "mean": (float(points[k][1]), float(intervals[k][0, 1]), float(intervals[k][1, 1]))}
            for k in scores}


def probability_of_improvement(scores: dict[str, np.ndarray], pairs: list[tuple[str, str]], seed: int = 0,
                               reps: int = REPS) -> dict[tuple[str, str], tuple[float, float, float]]:  # fmt: skip
    """P(X > Y) (Mann-Whitney, averaged over tasks) with its 95 % stratified bootstrap interval, per pair."""
    rly, metrics = import_rliable()
    data = {f"{x}|{y}": (np.asarray(scores[x], dtype=float), np.asarray(scores[y], dtype=float)) for x, y in pairs}
    with warnings.catch_warnings(), _seeded_global_rng(seed):
        warnings.simplefilter("ignore", FutureWarning)
        points, intervals = rly.get_interval_estimates(
            data, metrics.probability_of_improvement, reps=reps, confidence_interval_size=CONFIDENCE,
            random_state=np.random.RandomState(seed))
    out = {}
    for x, y in pairs:
        point, (low, high) = np.ravel(points[f"{x}|{y}"])[0], np.ravel(intervals[f"{x}|{y}"])
        out[(x, y)] = (float(point), float(low), float(high))
    return out
