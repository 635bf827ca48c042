"""Bad input, told apart from bugs.

`BadInput` is raised for input the user can fix: a task file, a command-line option or an argument of the Python
API that is out of range, malformed or contradictory. The command line reports it in one line with exit status 2
before any work starts; any other exception is a bug and is reported as an internal error (exit status 1).
`BadInput` derives from ValueError, so `except ValueError` in user code keeps catching it.

Messages name the field or option and the value; `shown(value)` cuts a value to a length that fits one line.
`check_real` and `check_integer` are the checkers of numbers, `check_array` that of arrays of numbers,
`check_instance` that of types; they live here, not in drakevs.config, so that the core modules (which
drakevs.config imports) can check their own parameters.
"""
from __future__ import annotations

import math
import re

SHOWN_CHARS = 60  # a value echoed in a message is cut to about this many characters
_LINE_BREAK = re.compile(r"\s*[\r\n\v\f\x1c-\x1e\x85\u2028\u2029]\s*")  # what str.splitlines splits at


class BadInput(ValueError):
    """Input the user can fix: the message is one line naming the field or option and the value (line breaks in
    the text given, with the indentation around them, become one space)."""

    def __init__(self, message="", *args):
        super().__init__(_LINE_BREAK.sub(" ", str(message)).strip(), *args)


def shown(value, limit: int = SHOWN_CHARS) -> str:
    """repr(value) on one line (the line breaks of a numpy array's repr, with the indentation around them, become
    one space), cut to about `limit` characters (a 100 kB method name is echoed as its first few words)."""
    text = _LINE_BREAK.sub(" ", repr(value))
    if len(text) <= limit:
        return text
    return f"{text[:limit]}… ({len(text)} characters)"


def shown_path(path, limit: int = 300) -> str:
    """A path as text, cut in the middle past `limit` characters (control characters escaped)."""
    text = repr(str(path))[1:-1]
    return text if len(text) <= limit else f"{text[:limit // 2]}…{text[-limit // 2:]}"


def one_line(text: str, limit: int = 400) -> str:
    """The first line of a message, cut to `limit` characters."""
    lines = str(text).strip().splitlines()
    line = lines[0] if lines else ""
    return line if len(line) <= limit else line[:limit] + "…"


def check_real(where: str, value, low=None, high=None, *, low_open=False, high_open=False) -> float:
    """value as a float, or BadInput naming `where` if it is not a finite real number in [low, high]."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not _is_numpy_real(value):
        raise BadInput(f"{where} must be a number, got {shown(value)}")
    try:
        x = float(value)
    except OverflowError:  # an int past float's range
        raise BadInput(f"{where} = {shown(value)} is out of range") from None
    if not math.isfinite(x):
        raise BadInput(f"{where} must be finite, got {shown(value)}")
    if low is not None and (x < low or (low_open and x == low)):
        raise BadInput(f"{where} must be {'above' if low_open else 'at least'} {low:g}, got {shown(value)}")
    if high is not None and (x > high or (high_open and x == high)):
        raise BadInput(f"{where} must be {'below' if high_open else 'at most'} {high:g}, got {shown(value)}")
    return x


def check_integer(where: str, value, low=None, high=None) -> int:
    """value as an int, or BadInput naming `where` if it is not an integer in [low, high] (a float with no fraction,
    such as 640.0, counts; the message echoes the value given)."""
    given = value
    if isinstance(value, bool):
        raise BadInput(f"{where} must be an integer, got {shown(given)}")
    if isinstance(value, float) or _is_numpy_real(value):
        if not (math.isfinite(float(value)) and float(value) == int(value)):
            raise BadInput(f"{where} must be an integer, got {shown(given)}")
        value = int(value)
    if not isinstance(value, int):
        raise BadInput(f"{where} must be an integer, got {shown(given)}")
    if low is not None and value < low:
        raise BadInput(f"{where} must be at least {low}, got {shown(given)}")
    if high is not None and value > high:
        raise BadInput(f"{where} must be at most {high}, got {shown(given)}")
    return value


def check_array(where: str, value, shape: tuple | None = None, *, finite: bool = True, bools: bool = False):
    """value as a float64 array, or BadInput naming `where` if it is not an array of numbers (strings, also numeric
    ones such as "1.0", None, objects, complex numbers, ragged lists; booleans unless `bools`, for a mask), not of
    `shape` (when given) or, with `finite`, holds NaN or ±inf."""
    import numpy as np
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):  # a ragged list
        array = None
    if array is None or array.dtype.kind not in ("iufb" if bools else "iuf"):
        got = f"an array of {array.dtype}" if isinstance(value, np.ndarray) else shown(value)
        raise BadInput(f"{where} must be an array of numbers{' or booleans' if bools else ''}, got {got}")
    array = array.astype(float)  # a copy: the caller's array is never the one kept
    if shape is not None and array.shape != tuple(shape):
        raise BadInput(f"{where} must have shape {tuple(shape)}, got {array.shape}")
    if finite and not np.all(np.isfinite(array)):
        raise BadInput(f"{where} must be finite, got {shown(array.tolist())}")
    return array


def check_instance(where: str, value, cls, allow_none: bool = False):
    """value itself if it is a `cls` (or None with `allow_none`); BadInput naming `where` otherwise."""
    if (value is None and allow_none) or isinstance(value, cls):
        return value
    raise BadInput(f"{where} must be a {cls.__module__}.{cls.__name__}, got {type(value).__name__}")


def _is_numpy_real(value) -> bool:
    import numpy as np
    return isinstance(value, (np.integer, np.floating))
