"""Output paths checked and created before any work, and cleaned up if the work fails.

    with OutputPlan() as outputs:
        out = outputs.directory(args.out, "--out", writes=("log.csv", "runs/"))  # BadInput now if it cannot be a
        html = outputs.file(args.html, "--html")     # writable directory (file), or a name it writes is taken
        ... the simulation, then the writes ...

While the block runs, the plan records what this process writes into its directories: every file opened for
writing (a file opened to append is recorded only if it did not exist yet), every directory made and every rename
of a recorded file (a `<name>.partial` temporary renamed into place). It learns of them from Python's audit
events (sys.addaudithook), so every writer is covered without registering its files. On any exception inside the
block (bad input found later, a bug, Ctrl-C) the plan deletes the recorded files, except the names in `keep` (a
sweep keeps its runs.csv, whose every row is a finished run), then removes the recorded directories and those it
created that are left empty: a failed command leaves nothing behind as if it were complete, and never deletes a
file it did not write (the user's own files in --out, older or written meanwhile, stay).
"""
from __future__ import annotations

import os
import stat
import sys
from pathlib import Path

from drakevs.errors import BadInput, shown_path

PARTIAL_SUFFIX = ".partial"
_ACTIVE_PLANS: list["OutputPlan"] = []  # the plans whose block is running: they record what this process writes
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND
_TRUNCATE_FLAGS = os.O_TRUNC | os.O_EXCL


def _written_path(event: str, args) -> tuple[str, str, str | None] | None:
    """(kind, path, old path) of an audit event that writes: ("file", path, None), ("dir", path, None) or
    ("rename", new, old); None for any other event."""
    if event == "open":
        path, mode, flags = args
        if isinstance(mode, str):
            if "w" in mode or "x" in mode:
                return "file", path, None
            if "a" in mode or "+" in mode:
                return ("file", path, None) if not os.path.lexists(path) else None
            return None
        if flags is not None and flags & _WRITE_FLAGS:  # os.open: recorded if it makes or empties the file
            return ("file", path, None) if flags & _TRUNCATE_FLAGS or not os.path.lexists(path) else None
        return None
    if event == "os.mkdir":
        return ("dir", args[0], None) if not os.path.lexists(args[0]) else None
    if event == "os.rename":
        return "rename", args[1], args[0]
    return None


def _audit(event: str, args) -> None:
    if not _ACTIVE_PLANS or event not in ("open", "os.mkdir", "os.rename"):
        return
    try:
        written = _written_path(event, args)
        if written is None:
            return
        kind, path, old = written
        if isinstance(path, int) or path is None or isinstance(old, int):  # a file descriptor: not a name
            return
        path = os.path.abspath(os.fsdecode(path))
        old = None if old is None else os.path.abspath(os.fsdecode(old))
        for plan in list(_ACTIVE_PLANS):
            plan._record(kind, path, old)
    except Exception:  # an audit hook must never break the call it watches
        pass


sys.addaudithook(_audit)


def _problem(path: Path) -> str | None:
    """Why `path` cannot become a directory, or None."""
    if "\0" in str(path):
        return "holds a NUL byte, which no path may hold"
    try:
        if path.exists():
            return None if path.is_dir() else "is an existing file, not a directory"
        for parent in path.parents:
            if parent.exists():
                return None if parent.is_dir() else f"is below {shown_path(parent)}, which is a file"
    except OSError as err:  # a name too long, a directory that may not be looked into
        return f"cannot be looked up ({err.strerror or err})"
    return None


def check_output_directory(path, option: str = "--out") -> Path:
    """`path` as a Path if it is, or can be made, a writable directory; BadInput naming `option` otherwise.
    Creates nothing (OutputPlan.directory creates it)."""
    if path is None or str(path).strip() == "":
        raise BadInput(f"{option} is empty; give a directory")
    path = Path(path)
    problem = _problem(path)
    if problem:
        raise BadInput(f"{option} {shown_path(path)} {problem}")
    return path


def check_output_file(path, option: str) -> Path:
    """`path` as a Path if it can be written as a file by writing `<name>.partial` and renaming it over `path`;
    BadInput naming `option` otherwise (see OutputPlan.file). Creates nothing."""
    if path is None or str(path).strip() == "":
        raise BadInput(f"{option} is empty; give a file name")
    text, path = str(path), Path(path)
    if text.endswith(os.sep):
        raise BadInput(f"{option} {shown_path(text)} is a directory; give a file name")
    problem = _name_problem(path)
    if problem:
        raise BadInput(f"{option} {shown_path(text)} {problem}")
    if path.is_dir():
        raise BadInput(f"{option} {shown_path(text)} is a directory; give a file name")
    problem = _problem(path.parent)
    if problem:
        raise BadInput(f"{option} {shown_path(text)}: its directory {shown_path(path.parent)} {problem}")
    _check_names(path.parent, [path.name], option)
    return path


class OutputPlan:
    """The output paths of one command: checked and created on entry, cleaned up on failure (module docstring)."""

    def __init__(self, keep=()):
        self.created: list[Path] = []   # directories this plan made, outermost first
        self.directories: list[Path] = []
        self.files: list[Path] = []
        self.keep = set(keep)
        self.written: dict[str, str] = {}  # absolute path -> "file" or "dir", what this process wrote in the block
        self._scopes: list[str] = []  # the absolute paths of self.directories

    def __enter__(self):
        _ACTIVE_PLANS.append(self)
        return self

    def directory(self, path, option: str = "--out", writes=()) -> Path | None:
        """Check `path`, create it (and its parents), prove it writable; None stays None.

        writes: the names the command will write into it (a name ending in '/' a directory; a file's
        `<name>.partial` temporary is checked too): BadInput naming `option` if one exists and is not of its kind
        (a directory where a file goes, a FIFO, a device), before any work."""
        if path is None:
            return None
        path = check_output_directory(path, option)
        _check_names(path, writes, option)
        missing = [p for p in (path, *path.parents) if not p.exists()][::-1]
        try:
            for p in missing:
                p.mkdir()
                self.created.append(p)
            self._probe(path, option)
        except OSError as err:
            self.remove_created()
            raise BadInput(f"{option} {shown_path(path)}: cannot write there ({err.strerror or err})") from None
        self.directories.append(path)
        self._scopes.append(os.path.abspath(path))
        return path

    def file(self, path, option: str) -> Path | None:
        """Check that `path` can be written as a file (its directory is created); None stays None.

        BadInput naming `option`, before any work, for an empty name, a directory, a name its file system cannot
        hold (too long), an existing entry that is not a regular file (a FIFO, a device, a socket, a dangling
        symbolic link: the file is written to `<name>.partial` and renamed over it) or a file not writable."""
        if path is None:
            return None
        path = check_output_file(path, option)
        self.directory(path.parent, option)
        if path.exists() and not os.access(path, os.W_OK):
            raise BadInput(f"{option} {shown_path(path)}: the file is not writable")
        self.files.append(path)
        return path

    def _probe(self, directory: Path, option: str) -> None:
        probe = directory / f".drakevs-write-test-{os.getpid()}{PARTIAL_SUFFIX}"
        with open(probe, "w"):
            pass
        probe.unlink()

    def _record(self, kind: str, path: str, old: str | None) -> None:
        """Note a write of this process (see _audit) if it is inside one of this plan's directories."""
        if kind == "rename":  # a recorded file or directory moved: its record (and those below it) moves along
            moved = self._below(old)
            for p in [*moved, *self._below(path)]:  # what was at the new name is gone; what is there now is old's
                self.written.pop(p, None)
            for p, k in moved.items():
                self.written[path + p[len(old):]] = k
            return
        if any(path == d or path.startswith(d + os.sep) for d in self._scopes):
            self.written.setdefault(path, kind)

    def _below(self, top: str) -> dict[str, str]:
        """The records of `top` and of what is below it."""
        return {p: k for p, k in self.written.items() if p == top or p.startswith(top + os.sep)}

    def __exit__(self, exc_type, exc, tb):
        if self in _ACTIVE_PLANS:
            _ACTIVE_PLANS.remove(self)
        if exc_type is not None:
            self.clean_up()
        return False

    def clean_up(self) -> None:
        """Delete what this command wrote (see the module docstring) and the directories it made left empty."""
        files = [p for p, kind in self.written.items() if kind == "file" and os.path.basename(p) not in self.keep]
        for path in files:
            try:
                if stat.S_ISREG(os.lstat(path).st_mode) or os.path.islink(path):
                    os.unlink(path)
            except OSError:
                pass
        dirs = [p for p, kind in self.written.items() if kind == "dir"]
        for path in sorted(dirs, key=lambda p: -p.count(os.sep)):  # innermost first; only if empty
            try:
                os.rmdir(path)
            except OSError:
                pass
        self.written = {}
        self.remove_created()

    def remove_created(self) -> None:
        """Remove the directories this plan created, innermost first, those left empty only."""
        for p in reversed(self.created):
            try:
                p.rmdir()  # only if empty: never a finished file
            except OSError:
                pass
        self.created = [p for p in self.created if p.exists()]


def _kind(path: Path) -> str | None:
    """What is at `path`, in words, if it is neither a regular file nor a directory (symbolic links followed)."""
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        return "a dangling symbolic link" if path.is_symlink() else None
    except OSError as err:
        return f"a name that cannot be looked up ({err.strerror or err})"
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    for test, name in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _check_names(directory: Path, names, option: str) -> None:
    """BadInput naming `option` if one of `names` (relative to `directory`; ending in '/' for a directory) exists
    and is not of its kind, or a file's `<name>.partial` temporary is taken by anything but a regular file."""
    for name in names:
        want_dir = name.endswith("/")
        candidates = [directory / name.rstrip("/")]
        if not want_dir:
            candidates.append(directory / (name + PARTIAL_SUFFIX))
        for path in candidates:
            kind = _kind(path)
            if kind is None and not want_dir and path.is_dir():
                kind = "a directory"
            if kind is None and want_dir and path.exists() and not path.is_dir():
                kind = "a file, where a directory goes"
            if kind is not None:
                raise BadInput(f"{option}: {shown_path(path)} exists and is {kind}; the command writes a "
                               f"{'directory' if want_dir else 'regular file'} there (remove it or give another path)")


def _name_problem(path: Path) -> str | None:
    """Why the file system cannot hold `path` (or its `.partial` temporary) as a name, or None."""
    if "\0" in str(path):
        return "holds a NUL byte, which no path may hold"
    existing = next((p for p in (path.parent, *path.parent.parents) if _exists(p)), Path("."))
    try:
        name_max = os.pathconf(existing, "PC_NAME_MAX")
        path_max = os.pathconf(existing, "PC_PATH_MAX")
    except (OSError, ValueError):
        name_max, path_max = 255, 4096
    for part in path.parts[:-1]:
        if len(os.fsencode(part)) > name_max:
            return f"has a name of {len(os.fsencode(part))} bytes, more than the {name_max} its file system allows"
    if len(os.fsencode(path.name + PARTIAL_SUFFIX)) > name_max:
        return (f"has a file name of {len(os.fsencode(path.name))} bytes; with its {PARTIAL_SUFFIX} temporary that "
                f"is more than the {name_max} its file system allows")
    if len(os.fsencode(os.path.abspath(path) + PARTIAL_SUFFIX)) >= path_max:
        return f"is longer than the {path_max} bytes a path may have"
    return None


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except OSError:
        return False
