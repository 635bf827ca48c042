"""drakevs.precompile: the parts compiled ahead of a command, in processes of their own, recorded once done."""
from __future__ import annotations

import pytest

import drakevs.cli
import drakevs.core.jit
from drakevs import precompile
from drakevs.cli import main
from drakevs.core.law import METHODS, get_method


@pytest.fixture
def marker(tmp_path, monkeypatch):
    """A stamp of the compiled sources of our own (so the checkout's marker is not touched): the marker beside it."""
    stamp = tmp_path / "njit-sources.sha1"
    stamp.write_text("0123abcd")
    monkeypatch.setattr(drakevs.core.jit, "STAMP", stamp)
    return stamp.with_name("precompiled.txt")


@pytest.mark.parametrize("method", METHODS)
def test_the_groups_ahead_of_runs_cover_the_step_and_the_stability_analysis(method):
    groups = precompile.for_runs([method])
    parts = [part for group in groups for part in group]
    assert len(groups) == 2 and len(parts) == len(set(parts)) and set(parts) <= set(precompile.PARTS)
    assert {"step", "stability"} <= set(parts)
    assert ("step-qp" in parts) == get_method(method).constrained


def test_a_part_that_runs_is_recorded_and_not_run_again(marker):
    assert precompile.done_parts() == set()
    lines = []
    assert precompile.ahead([["step"]], lines.append)  # compiled by the suite: loaded from the cache
    assert precompile.done_parts() == {"step"} and any(line.startswith("precompile step: ") for line in lines)
    assert marker.read_text().splitlines()[0].startswith("0123abcd")
    lines.clear()
    assert precompile.ahead([["step"]], lines.append) and lines == []  # nothing left to do: no process


def test_a_part_that_fails_is_not_recorded(marker):
    lines = []
    assert not precompile.ahead([["no-such-part"]], lines.append)
    assert precompile.done_parts() == set()
    assert "failed (exit 2)" in lines[0] and "no-such-part" in lines[-1]


def test_other_sources_make_the_record_void(marker):
    marker.write_text("ffff \nstep\nstability\n")
    assert precompile.done_parts() == set()


def test_a_marker_that_cannot_be_written_means_nothing_is_run(marker, monkeypatch):
    marker.mkdir()  # a directory where the file should be: writing it fails
    lines = []
    assert not precompile.ahead([["step"]], lines.append) and lines == []


def test_an_unknown_part_on_the_command_line_is_refused(capsys):
    assert precompile.main(["step", "bogus"]) == 2
    assert "bogus" in capsys.readouterr().err
    assert precompile.main([]) == 2


def test_the_command_line_compiles_ahead_after_its_checks_only(monkeypatch, tmp_path):
    calls = []
    monkeypatch.setattr(drakevs.cli, "ahead_of_runs", lambda methods, say: calls.append(list(methods)))
    assert main(["run", "--method", "nope", "--duration", "0.1"]) == 2
    assert main(["run", "--task", "seed2", "--duration", "0.1", "--gain", "-1"]) == 2
    assert main(["compare", "--methods", "hybrid,nope", "--out", str(tmp_path / "c0")]) == 2
    assert calls == [] and not (tmp_path / "c0").exists()
    assert main(["run", "--task", "seed2", "--method", "qp", "--duration", "0.1"]) == 0
    assert main(["compare", "--methods", "hybrid,ibvs", "--task", "seed2", "--duration", "0.1", "--out",
                 str(tmp_path / "c1")]) == 0
    assert calls == [["qp"], ["hybrid", "ibvs"]]


def test_the_announcement_names_what_happens(marker, monkeypatch):
    lines = []
    monkeypatch.setattr(precompile, "ahead", lambda groups: lines.append(groups))
    monkeypatch.setenv("DRAKEVS_PRECOMPILE", "0")  # (as tests/conftest.py sets it): off
    precompile.ahead_of_runs(["hybrid"], lines.append)
    assert lines == []
    monkeypatch.delenv("DRAKEVS_PRECOMPILE")
    precompile.ahead_of_runs(["hybrid"], lines.append)
    assert "compiling" in lines[0] and "once" in lines[0] and lines[1] == precompile.for_runs(["hybrid"])
    lines.clear()
    marker.write_text(f"{precompile._marker()[1]}\nstability\nstep\n")  # both parts done
    precompile.ahead_of_runs(["hybrid"], lines.append)
    assert lines == []


def test_no_process_to_be_had_changes_nothing(marker, monkeypatch):
    def refuse(*args, **kwargs):
        raise OSError("no such file")
    monkeypatch.setattr(precompile.subprocess, "Popen", refuse)
    lines = []
    assert not precompile.ahead([["step"]], lines.append)
    assert precompile.done_parts() == set() and "no process started" in lines[0]


def test_a_part_past_its_time_is_stopped_and_not_recorded(marker, monkeypatch):
    monkeypatch.setattr(precompile, "TIMEOUT_S", 0.01)
    lines = []
    assert not precompile.ahead([["step"]], lines.append)
    assert precompile.done_parts() == set() and "failed" in lines[0]
