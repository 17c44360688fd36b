"""numba is optional: ``njit`` compiles when numba is installed and is a no-op decorator otherwise."""

from __future__ import annotations

try:
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

    def njit(*args, **kwargs):  # type: ignore[no-redef]
        if args and callable(args[0]):
            return args[0]
        return lambda fn: fn


__all__ = ["HAVE_NUMBA", "njit"]
