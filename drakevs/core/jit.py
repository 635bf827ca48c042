"""`njit`: numba's compiler for the scalar loops of one control step (core.step), cached beside the source.

Without numba the functions run as plain Python: the same numbers, ~50x slower.
"""
from __future__ import annotations

try:
    from numba import njit as _numba_njit
except ImportError:  # pragma: no cover - numba is a dependency; this keeps a platform without its wheels working
    _numba_njit = None


def njit(function):
    """Compiles `function` in nopython mode on its first call (then cached on disk), if numba is there."""
    if _numba_njit is None:  # pragma: no cover
        return function
    return _numba_njit(cache=True, nogil=True)(function)
