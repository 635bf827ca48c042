"""Before the tests: numba's compilation of drakevs, once and in two processes side by side (drakevs.precompile).

Only for the whole suite (pytest without file or test arguments: a run of a few tests compiles just what they
need, as before). Skipped for the parts already compiled for these sources (drakevs.precompile's marker) and in
the pytest-xdist workers (the controller compiles before it starts them).
"""
from __future__ import annotations

import os
import time

import pytest

# The command line's own compilation ahead of its runs (drakevs.precompile.ahead_of_runs) off in the tests: what a
# test's command prints must not depend on what an earlier process left compiled. The suite compiles below.
os.environ["DRAKEVS_PRECOMPILE"] = "0"

# The two processes' parts, balanced by their compile times on a fresh clone (examples/measurements/one_step.md,
# "Fifteenth session"). A callee both reach is compiled by the first and loaded by the other: the second group
# compiles the stability step before the first's batch loop needs it.
SUITE_GROUPS = [["step-qp", "batch-qp"], ["batch", "diagram", "diagram-qp", "stability", "step"]]


def pytest_sessionstart(session):
    if hasattr(session.config, "workerinput"):  # an xdist worker: the controller compiled
        return
    if session.config.args_source != pytest.Config.ArgsSource.TESTPATHS:  # some tests named: not the suite
        return
    from drakevs.precompile import ahead, done_parts
    if done_parts() >= {part for group in SUITE_GROUPS for part in group}:
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    say = reporter.write_line if reporter is not None else print
    start = time.perf_counter()
    ahead(SUITE_GROUPS, say)  # a part that fails: the tests that reach the same code will report it
    say(f"precompile: {time.perf_counter() - start:.0f} s")
