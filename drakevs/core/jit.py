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


@njit
def _first_compiled_call(x):
    return x + 1.0


# numba sets up its compiler (~0.8 s, scipy.linalg included) on the first call of any compiled function. Paying it
# here, at import, keeps it out of the first control step, so a run's wall time is the run's.
_first_compiled_call(0.0)
