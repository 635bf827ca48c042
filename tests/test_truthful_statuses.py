"""Statuses that tell the truth, end to end through the command line: a run whose pose, pixels, depths or twist
become non-finite ends `diverged` at that step, with its log kept up to it, finite metrics or none (null), and
never `converged` or `timeout`; the documented fault nan_from_s: 0 is accepted. (A hand-eye error of 1e308 m is
bad input: the validator bounds it, tests/test_unusual_inputs.py.)"""
import csv
import json
import math

import pytest

from drakevs.cli import main

RUNS = [
    ("gain-1e300", ["--gain", "1e300"]),
    ("gain-1e300-with-hand-eye", ["--gain", "1e300", "--hand-eye", "0.01,0,0,0,0.02,0"]),
    ("gain-1e300-with-latency", ["--gain", "1e300", "--latency", "2"]),
    ("nan-pixel-from-the-start", ["--nan-from", "0"]),
    ("nan-pixel-mid-run", ["--nan-from", "0.5"]),
    ("gain-1e300-pbvs", ["--gain", "1e300", "--method", "pbvs"]),
    ("gain-1e300-kc2011", ["--gain", "1e300", "--method", "kc2011"]),
]


def _finite_or_null(value):
    return value is None or isinstance(value, (bool, str)) or math.isfinite(value)


@pytest.mark.parametrize("name,extra", RUNS, ids=[r[0] for r in RUNS])
def test_a_non_finite_state_ends_the_run_diverged(tmp_path, capsys, name, extra):
    out = tmp_path / "out"
    code = main(["run", "--duration", "2", "--out", str(out), "--json"] + extra)
    captured = capsys.readouterr()
    assert code == 0, captured.err
    result = json.loads(captured.out)
    assert result["status"] == "diverged", result
    assert not result["metrics"]["converged"]
    assert all(_finite_or_null(v) for v in result["metrics"].values()), result["metrics"]
    assert result["sim_time_s"] < 2.0  # it stopped at the step, not at the end
    with open(out / "log.csv") as f:
        rows = list(csv.reader(f))
    assert len(rows) >= 2  # the log is kept up to the divergence
    header, last = rows[0], rows[-1]
    assert float(last[header.index("t")]) <= result["sim_time_s"] + 1e-9


def test_nan_from_zero_is_accepted_as_documented(capsys):
    assert main(["run", "--duration", "0.5", "--nan-from", "0"]) == 0, capsys.readouterr().err
