"""`njit`: numba's compiler for the compiled functions of drakevs (core's formulas, the step, the batch loop),
cached beside the source.

numba's cache of a function is keyed on its own file only, yet a compiled caller carries its compiled callees
(from other files) inside it: after an edit of, say, core/features.py, core/step.py's cached code would still run
the old rows. So the caches of every file that compiles with `njit` are dropped together whenever any of those
files changes (a hash of their sources, checked at import).

Without numba the functions run as plain Python: the same numbers, ~50x slower.
"""
from __future__ import annotations

import hashlib
import types
from pathlib import Path

import numpy as np


# The hash of the sources that compile with `njit`, as of their caches (drakevs.precompile keeps its marker beside).
STAMP = Path(__file__).resolve().parent / "__pycache__" / "njit-sources.sha1"


def _drop_stale_caches() -> None:
    root = Path(__file__).resolve().parents[1]  # the drakevs package
    sources = sorted(p for p in root.rglob("*.py") if "njit" in p.read_text(encoding="utf-8", errors="ignore"))
    digest = hashlib.sha1(b"".join(p.read_bytes() for p in sources)).hexdigest()
    try:
        if STAMP.exists() and STAMP.read_text() == digest:
            return
        for source in sources:
            for cached in (source.parent / "__pycache__").glob(source.stem + ".*.nb[ic]"):
                cached.unlink(missing_ok=True)
        STAMP.parent.mkdir(exist_ok=True)
        STAMP.write_text(digest)
    except OSError:  # a read-only install: numba then caches elsewhere or not at all
        pass


_drop_stale_caches()

try:
    from numba import njit as _numba_njit
    from numba.extending import overload
    from numba.types import NoneType
except ImportError:  # pragma: no cover - numba is a dependency; this keeps a platform without its wheels working
    _numba_njit = overload = NoneType = None


# LLVM's `contract` flag alone: a multiply and the add that uses it may become one FMA instruction (a third fewer
# floating-point operations in the control step's sums; examples/measurements/one_step.md, "Fifth session").
FUSED_MULTIPLY_ADD = ("contract",)
# What every compiled function of drakevs is compiled with (`njit`; also a `numba.extending.overload`'s jit_options:
# `overload` is numba's, for a function whose compiled form depends on its argument types).
COMPILE_OPTIONS = dict(nogil=True, error_model="numpy", fastmath=set(FUSED_MULTIPLY_ADD))


def njit(function=None, *, inline: bool = False):
    """Compiles `function` in nopython mode on its first call (then cached on disk), if numba is there.

    Division by zero follows numpy (inf or NaN, which the callers test for), not Python (an exception).
    Multiply-adds may be fused (`FUSED_MULTIPLY_ADD`): a·b + c is then rounded once, not twice, so the compiled
    code and its plain-Python form can differ in the last bit. Nothing else of IEEE arithmetic is relaxed (NaN,
    inf, signed zeros and the order of sums are kept).
    `inline=True` (`@njit(inline=True)`) is for the small leaf formulas of the step: numba then compiles them
    into their callers, without a call and the reference counting of its array arguments.
    """
    if function is None:
        return lambda f: njit(f, inline=inline)
    if _numba_njit is None:  # pragma: no cover
        return function
    return _numba_njit(cache=True, inline="always" if inline else "never", **COMPILE_OPTIONS)(function)


def njit_uncounted(function):
    """`function` compiled without numba's reference counting of arrays (its own cache entry, `<name>_uncounted`).

    numba counts the references of every array view it makes (X[b], x[2:5]) with two calls and two atomic updates,
    and keeps those it cannot prove unneeded. Without the counting a view costs nothing, but nothing compiled into
    the function may allocate an array (numba then refuses to compile it), so this is only for a loop over
    caller-owned arrays and scratch.
    """
    if _numba_njit is None:  # pragma: no cover
        return function
    copy = types.FunctionType(function.__code__, function.__globals__, function.__name__ + "_uncounted",
                              function.__defaults__, function.__closure__)
    copy.__qualname__ = function.__qualname__ + "_uncounted"
    copy.__doc__ = function.__doc__
    return _numba_njit(cache=True, _nrt=False, **COMPILE_OPTIONS)(copy)


def compiled_array(a, dtype=float) -> np.ndarray:
    """`a` as a compiled function takes it: a C-contiguous, writable array of `dtype` (a copy only where `a` is not
    one already). numba compiles a function once per type of each argument, and a read-only or strided array is
    another type: each core function that hands a caller's arrays to compiled code passes them through this, so
    that one specialisation serves every caller."""
    return np.require(a, dtype=dtype, requirements="CW")


@njit
def _first_compiled_call(x):
    return x + 1.0


# numba sets up its compiler (~0.8 s, scipy.linalg included) on the first call of any compiled function. Paying it
# here, at import, keeps it out of the first control step, so a run's wall time is the run's.
_first_compiled_call(0.0)
