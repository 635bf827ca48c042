"""A sweep killed mid-way (SIGINT, as Ctrl-C sends; SIGKILL, as a crash or the OOM killer does) and then rerun:
no finished run lost, none duplicated, no partial row or file taken for a whole one."""
import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from drakevs.sweep import RUN_FIELDS, read_runs

ROOT = Path(__file__).resolve().parents[1]
TASKS, METHODS = "random:4:7", "ibvs,pbvs"
PAIRS = 8


def _sweep_command(out, workers=1):
    return [sys.executable, "-m", "drakevs.cli", "sweep", "--tasks", TASKS, "--methods", METHODS, "--duration", "1",
            "--out", str(out), "--quiet", "--workers", str(workers)]


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _data_lines(path):
    if not path.exists():
        return 0
    return max(path.read_bytes().count(b"\n") - 1, 0)


def _as_a_terminal_job():
    """SIGINT's default action restored in the sweep's process, as a terminal's foreground job has it. A test run
    started in the background of a non-interactive shell (`cmd &`, as CI scripts and pytest-xdist's workers may be)
    ignores SIGINT, and a process inherits that: Python then installs no KeyboardInterrupt handler, and the sweep
    would rightly go on past the signal."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_and_kill_after(out, sig, rows, workers=1, timeout=600):
    """Start a sweep, wait until `rows` runs are in runs.csv, send `sig` to its process group; its exit code."""
    proc = subprocess.Popen(_sweep_command(out, workers), env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True, preexec_fn=_as_a_terminal_job)
    deadline = time.monotonic() + timeout
    try:
        while _data_lines(out / "runs.csv") < rows:
            if proc.poll() is not None:
                pytest.fail(f"the sweep ended before it was killed: {proc.stderr.read().decode()[-2000:]}")
            if time.monotonic() > deadline:
                pytest.fail("the sweep wrote no rows in time")
            time.sleep(0.05)
        os.killpg(proc.pid, sig)
        proc.wait(timeout=120)
        return proc.returncode, proc.stderr.read().decode()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _complete_rows(path):
    """Every line of runs.csv that ends with a newline, parsed (the header checked)."""
    data = path.read_bytes()
    whole = data[:data.rfind(b"\n") + 1].decode()
    rows = list(csv.reader(whole.splitlines()))
    assert rows[0] == list(RUN_FIELDS)
    return [dict(zip(RUN_FIELDS, r)) for r in rows[1:]]


def _rerun_and_check(out, before):
    result = subprocess.run(_sweep_command(out), env=_env(), capture_output=True, timeout=900)
    assert result.returncode == 0, result.stderr.decode()[-2000:]
    after = read_runs(out / "runs.csv")
    keys = [(r["task"], r["method"], r["robot"]) for r in after]
    assert len(keys) == PAIRS and len(set(keys)) == PAIRS  # every pair once: none lost, none duplicated
    by_key = {(r["task"], r["method"], r["robot"]): r for r in after}
    for r in before:  # what was finished before the kill is kept as it was
        assert by_key[(r["task"], r["method"], r["robot"])] == r
    assert all(r["status"] in ("converged", "timeout", "features_lost", "diverged") for r in after), after
    assert (out / "summary.md").exists() and not list(out.rglob("*.partial"))
    lines = (out / "runs.csv").read_bytes().split(b"\n")
    assert lines[-1] == b"" and all(line.count(b",") == len(RUN_FIELDS) - 1 for line in lines[1:-1] if
                                    b'"' not in line)


@pytest.mark.parametrize("workers", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_a_sweep_interrupted_with_sigint_keeps_every_finished_run(tmp_path, workers):
    out = tmp_path / "sweep"
    code, err = _start_and_kill_after(out, signal.SIGINT, rows=2, workers=workers)
    assert code == 130, err[-2000:]
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "drakevs: interrupted", err[-2000:]
    assert not list(out.rglob("*.partial")) and not (out / "summary.md").exists()
    before = _complete_rows(out / "runs.csv")
    assert 2 <= len(before) < PAIRS and before == read_runs(out / "runs.csv")
    _rerun_and_check(out, before)


def test_a_sweep_killed_with_sigkill_mid_write_loses_nothing_finished(tmp_path):
    out = tmp_path / "sweep"
    code, _ = _start_and_kill_after(out, signal.SIGKILL, rows=3, workers=2)
    assert code == -signal.SIGKILL
    before = _complete_rows(out / "runs.csv")
    assert len(before) >= 3
    # As if the kill had come in the middle of writing the next row: half a line, no newline.
    with open(out / "runs.csv", "ab") as f:
        f.write(b"random-7-00003,ibvs,free,diagram,conver")
    assert read_runs(out / "runs.csv") == [r for r in before]  # the half row is not taken for a whole one
    _rerun_and_check(out, before)
