"""Before the tests: numba's compilation of drakevs, once and in two processes side by side (tests/precompile.py).

Only for the whole suite (pytest without file or test arguments: a run of a few tests compiles just what they
need, as before). Skipped when it already ran for these sources (a marker beside drakevs.core.jit's stamp of the
compiled sources) and in the pytest-xdist workers (the controller runs it before it starts them).
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _marker() -> tuple[Path, str] | None:
    """(the marker's path, what it holds once these sources are compiled), or None without a stamp."""
    import drakevs.core.jit  # noqa: F401  (writes the stamp of the compiled sources, dropping stale caches)
    stamp = ROOT / "drakevs" / "core" / "__pycache__" / "njit-sources.sha1"
    if not stamp.exists():
        return None
    return stamp.with_name("precompiled.txt"), f"{stamp.read_text()} {os.environ.get('NUMBA_CACHE_DIR', '')}"


def pytest_sessionstart(session):
    if hasattr(session.config, "workerinput"):  # an xdist worker: the controller compiled
        return
    if session.config.args_source != pytest.Config.ArgsSource.TESTPATHS:  # some tests named: not the suite
        return
    try:
        import numba  # noqa: F401
    except ImportError:  # pragma: no cover - plain Python: nothing to compile
        return
    marker = _marker()
    if marker is not None and marker[0].exists() and marker[0].read_text() == marker[1]:
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    say = reporter.write_line if reporter is not None else print
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    start = time.perf_counter()
    parts = [subprocess.Popen([sys.executable, str(ROOT / "tests" / "precompile.py"), str(part)], cwd=ROOT, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for part in (0, 1)]
    failed = False
    for process in parts:
        output, _ = process.communicate()
        lines = output.strip().splitlines()
        if process.returncode != 0:  # the tests that reach the same code will report it
            failed = True
            say(f"tests/precompile.py failed (exit {process.returncode}); its last lines:")
            lines = lines[-15:]
        for line in lines:
            say(line)
    say(f"precompile: {time.perf_counter() - start:.0f} s")
    if marker is not None and not failed:
        try:
            marker[0].write_text(marker[1])
        except OSError:  # pragma: no cover - a read-only checkout
            pass
