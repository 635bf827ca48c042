"""Bad input, told apart from bugs.

`BadInput` is raised for input the user can fix: a task file, a command-line option or an argument of the Python
API that is out of range, malformed or contradictory. The command line reports it in one line with exit status 2
before any work starts; any other exception is a bug and is reported as an internal error (exit status 1).
`BadInput` derives from ValueError, so `except ValueError` in user code keeps catching it.

Messages name the field or option and the value; `shown(value)` cuts a value to a length that fits one line.
"""
from __future__ import annotations

SHOWN_CHARS = 60  # a value echoed in a message is cut to about this many characters


class BadInput(ValueError):
    """Input the user can fix: the message is one line naming the field or option and the value."""


def shown(value, limit: int = SHOWN_CHARS) -> str:
    """repr(value) cut to about `limit` characters (a 100 kB method name is echoed as its first few words)."""
    text = repr(value)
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
