"""Output paths checked and created before any work, and cleaned up if the work fails.

    with OutputPlan() as outputs:
        out = outputs.directory(args.out, "--out")     # BadInput now if it cannot be a writable directory
        html = outputs.file(args.html, "--html")       # BadInput now if it cannot be a writable file
        ... the simulation, then the writes ...

On any exception inside the block (bad input found later, a bug, Ctrl-C) the plan deletes what the command wrote
into its directories (every file modified since the plan started, and every `*.partial` temporary) except the
names in `keep` (a sweep keeps its runs.csv, whose every row is a finished run), then removes the directories it
created that are left empty: a failed command leaves nothing behind as if it were complete.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from drakevs.errors import BadInput, shown_path

PARTIAL_SUFFIX = ".partial"
# What drakevs writes: only such files, modified since the plan started, are deleted when a command fails (an
# output directory may be '.', holding the user's own files), looked for this many levels deep.
WRITTEN_SUFFIXES = (".csv", ".json", ".md", ".html", ".png", ".svg", ".dot", ".txt", PARTIAL_SUFFIX)
CLEAN_DEPTH = 3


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


class OutputPlan:
    """The output paths of one command: checked and created on entry, cleaned up on failure (module docstring)."""

    def __init__(self, keep=()):
        self.created: list[Path] = []   # directories this plan made, outermost first
        self.directories: list[Path] = []
        self.files: list[Path] = []
        self.keep = set(keep)
        self.started_ns = time.time_ns()

    def __enter__(self):
        return self

    def directory(self, path, option: str = "--out") -> Path | None:
        """Check `path`, create it (and its parents), prove it writable; None stays None."""
        if path is None:
            return None
        path = check_output_directory(path, option)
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
        return path

    def file(self, path, option: str) -> Path | None:
        """Check that `path` can be written as a file (its directory is created); None stays None."""
        if path is None:
            return None
        if str(path).strip() == "":
            raise BadInput(f"{option} is empty; give a file name")
        text, path = str(path), Path(path)
        if path.is_dir() or text.endswith(os.sep):
            raise BadInput(f"{option} {shown_path(text)} is a directory; give a file name")
        problem = _problem(path.parent)
        if problem:
            raise BadInput(f"{option} {shown_path(text)}: its directory {shown_path(path.parent)} {problem}")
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

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.clean_up()
        return False

    def clean_up(self) -> None:
        """Delete what the command wrote (see the module docstring) and the created directories left empty."""
        for path in self.files:
            self._delete_if_written(path)
        for directory in self.directories:
            for path in _walk(directory, CLEAN_DEPTH):
                self._delete_if_written(path)
        for directory in [*self.directories, *self.created]:  # empty sub-directories the writers made
            subs = [d for d in _walk(directory, CLEAN_DEPTH) if d.is_dir()]
            for sub in sorted(subs, key=lambda d: -len(d.parts)):
                _rmdir_if_empty(sub, self.started_ns)
        self.remove_created()

    def _delete_if_written(self, path: Path) -> None:
        try:
            if not path.is_file() or path.name in self.keep or not path.name.endswith(WRITTEN_SUFFIXES):
                return
            if path.name.endswith(PARTIAL_SUFFIX) or path.stat().st_mtime_ns >= self.started_ns:
                path.unlink()
        except OSError:
            pass

    def remove_created(self) -> None:
        """Remove the directories this plan created, innermost first, those left empty only."""
        for p in reversed(self.created):
            try:
                p.rmdir()  # only if empty: never a finished file
            except OSError:
                pass
        self.created = [p for p in self.created if p.exists()]


def _rmdir_if_empty(directory: Path, since_ns: int) -> None:
    try:
        if directory.stat().st_mtime_ns >= since_ns and not any(directory.iterdir()):
            directory.rmdir()
    except OSError:
        pass


def _walk(directory: Path, depth: int):
    """The entries below `directory`, at most `depth` levels down (no symlinked directories followed)."""
    if depth <= 0 or not directory.is_dir() or directory.is_symlink():
        return []
    try:
        entries = list(directory.iterdir())
    except OSError:
        return []
    out = []
    for entry in entries:
        out.append(entry)
        if entry.is_dir() and not entry.is_symlink():
            out.extend(_walk(entry, depth - 1))
    return out
