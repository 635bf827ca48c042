"""The command line's shape: --version, usage on a bare call, each subcommand with only its options, help on
every option, and the one path for errors (bad input exit 2 in one line, a bug exit 1 as an internal error,
--debug for the traceback)."""
import argparse

import pytest

import drakevs.cli as cli
from drakevs.cli import EXIT_BAD_INPUT, EXIT_INTERNAL_ERROR, INTERNAL_ERROR, build_parser, main
from drakevs.errors import BadInput


def _subparsers(parser):
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return action.choices


def _options(p):
    return {s for a in p._actions for s in a.option_strings}


def test_version_and_bare_usage(capsys):
    assert main(["--version"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("drakevs ") and len(out.split()) == 2
    assert main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: drakevs") and all(c in out for c in cli.COMMANDS)


def test_every_option_of_every_subcommand_has_help():
    parser = build_parser()
    for name, p in {"drakevs": parser, **_subparsers(parser)}.items():
        for a in p._actions:
            if a.option_strings or a.dest != "command":
                assert a.help and a.help.strip(), (name, a.option_strings or a.dest)
            # nothing user-visible cites internal documents
            assert "issue" not in (a.help or "").lower() and "SPEC" not in (a.help or ""), (name, a.help)
        for g in p._action_groups:
            assert "issue" not in (g.title or "").lower(), g.title


def test_each_subcommand_takes_only_its_options():
    subs = _subparsers(build_parser())
    run_options = {"--gain", "--duration", "--period", "--depth-scale", "--focal-scale", "--pixel-noise",
                   "--latency", "--occlude", "--hand-eye", "--seed", "--vision", "--pose", "--interaction"}
    assert run_options <= _options(subs["run"])
    assert run_options <= _options(subs["sweep"])
    assert run_options <= _options(subs["compare"])
    assert run_options <= _options(subs["report"])
    diagram = _options(subs["diagram"])
    assert not (run_options - {"--vision", "--pose"}) & diagram
    assert {"--task", "--method", "--robot", "--vision", "--pose", "--out", "--max-depth"} <= diagram
    assert _options(subs["demo"]) == {"-h", "--help", "--out", "--robot", "--debug"}


@pytest.mark.parametrize("argv,word", [
    (["diagram", "--gain", "2", "--out", "d"], "--gain"),
    (["diagram", "--pixel-noise", "1", "--out", "d"], "--pixel-noise"),
    (["demo", "--method", "ibvs"], "--method"),
    (["sweep", "--task", "seed1", "--out", "d"], "--task"),
    (["frobnicate"], "frobnicate"),
    (["run", "--gain"], "--gain"),
])
def test_options_a_subcommand_does_not_take_are_bad_input(tmp_path, capsys, monkeypatch, argv, word):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and word in err and err.startswith("drakevs: error: ")
    assert not list(tmp_path.iterdir())


def test_sweep_takes_the_run_options(tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["sweep", "--tasks", "seed1", "--methods", "ibvs", "--out", str(out), "--quiet", "--gain", "0.9",
            "--duration", "0.4", "--depth-scale", "1.2", "--pixel-noise", "0.5", "--seed", "3"]
    assert main(argv) == 0, capsys.readouterr().err
    from drakevs.sweep import read_runs
    (row,) = read_runs(out / "runs.csv")
    assert row["task"] == "seed1" and float(row["sim_time_s"]) == pytest.approx(0.4)


def test_config_from_args_maps_every_option_onto_its_field():
    args = build_parser().parse_args(["run", "--gain", "0.7", "--depth-scale", "1.5", "--occlude", "2:1:3",
                                      "--latency", "2", "--nan-from", "0", "--reference-point", "1",
                                      "--max-control-steps", "5000"])
    config = cli.config_from_args(args)
    assert config.gain == 0.7 and config.estimation.depth_scale == 1.5 and config.reference_point == 1
    assert config.faults.occlusions == ((2, 1.0, 3.0),) and config.faults.latency_steps == 2
    assert config.faults.nan_from_s == 0.0 and config.max_control_steps == 5000
    # every dest in the table is an option of `run`
    dests = {a.dest for a in _subparsers(build_parser())["run"]._actions}
    assert set(cli.RUN_OPTION_FIELDS) <= dests


def _raise(exc):
    def command(args):
        raise exc
    return command


@pytest.mark.parametrize("exc", [ValueError("a bug's own ValueError"), ZeroDivisionError("division by zero"),
                                 IndexError("index 7 is out of bounds"), RuntimeError("line 1\nline 2")])
def test_a_bug_is_an_internal_error_not_bad_input(capsys, monkeypatch, exc):
    monkeypatch.setitem(cli.COMMANDS, "run", _raise(exc))
    assert main(["run"]) == EXIT_INTERNAL_ERROR
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and INTERNAL_ERROR in err and "Traceback" not in err
    assert type(exc).__name__ in err


def test_debug_shows_the_traceback(capsys, monkeypatch):
    monkeypatch.setitem(cli.COMMANDS, "run", _raise(ZeroDivisionError("boom")))
    assert main(["--debug", "run"]) == EXIT_INTERNAL_ERROR
    assert "Traceback" in capsys.readouterr().err
    assert main(["run", "--debug"]) == EXIT_INTERNAL_ERROR  # after the subcommand too
    assert "Traceback" in capsys.readouterr().err
    monkeypatch.setitem(cli.COMMANDS, "run", _raise(BadInput("gain must be positive")))
    assert main(["run", "--debug"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().endswith("drakevs: error: gain must be positive")


def test_os_errors_name_the_file_and_the_problem(capsys, monkeypatch):
    monkeypatch.setitem(cli.COMMANDS, "run", _raise(PermissionError(13, "Permission denied", "/x/result.json")))
    assert main(["run"]) == EXIT_INTERNAL_ERROR
    err = capsys.readouterr().err
    assert err == "drakevs: error: /x/result.json: Permission denied\n"


def test_interrupt_exits_130(capsys, monkeypatch):
    monkeypatch.setitem(cli.COMMANDS, "run", _raise(KeyboardInterrupt()))
    assert main(["run"]) == 130
    assert capsys.readouterr().err == "drakevs: interrupted\n"


def test_a_huge_value_is_echoed_at_bounded_length(capsys):
    assert main(["run", "--method", "x" * 100_000]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and len(err) < 500 and "method" in err


@pytest.mark.parametrize("extra,rate,keep_open", [([], 1.0, False), (["--rate", "0"], None, False),
                                                  (["--rate", "2.5", "--keep-open"], 2.5, True)])
def test_meshcat_options_reach_the_live_run(tmp_path, monkeypatch, extra, rate, keep_open):
    import drakevs.live
    from drakevs.runner import run
    seen = {}

    def live(task, config, rate, keep_open, out):
        seen.update(rate=rate, keep_open=keep_open)
        return run(task, config), None

    monkeypatch.setattr(drakevs.live, "run_live", live)
    assert main(["run", "--duration", "0.1", "--meshcat", *extra]) == 0
    assert seen == {"rate": rate, "keep_open": keep_open}


@pytest.mark.parametrize("extra,engine", [([], "diagram"), (["--engine", "batch"], "batch"),
                                          (["--grid1", "0,1", "--grid2", "0.5", "--engine", "diagram"], "diagram")])
def test_map_options_reach_the_stability_map(tmp_path, monkeypatch, extra, engine):
    import drakevs.stability_map
    seen = {}

    def stability_map(task, config, a, b, values1, values2, out_dir, engine, progress):
        seen.update(engine=engine, values=(values1, values2))
        return {"summary": {"condition_holds": 0, "cells": 0, "converged": 0}}

    monkeypatch.setattr(drakevs.stability_map, "stability_map", stability_map)
    assert main(["report", "--out", str(tmp_path / "r"), "--map", "latency_steps", "gain", *extra]) == 0
    assert seen["engine"] == engine
    if "--grid1" in extra:
        assert seen["values"] == ((0, 1), (0.5,))


# --- printing never fails: a stdout or stderr whose encoding lacks a character of the text (PYTHONIOENCODING=ascii)

@pytest.mark.parametrize("encoding", ["ascii", "latin-1"])
@pytest.mark.parametrize("argv,status,stream", [
    (["run", "--help"], 0, "stdout"),                       # 'μ' in the help of --gain
    (["sweep", "--help"], 0, "stdout"),
    (["run", "--duration", "0.1"], 0, "stdout"),            # 'Ĵ' in the note of a run
    (["run", "--task", "ĵ€.yaml"], 2, "stderr"),            # a bad value echoed in the error line
])
def test_output_on_a_stream_that_cannot_encode_the_text_is_escaped_not_an_error(monkeypatch, encoding, argv, status,
                                                                                  stream):
    import io
    import sys
    buffers = {name: io.BytesIO() for name in ("stdout", "stderr")}
    for name, buffer in buffers.items():
        monkeypatch.setattr(sys, name, io.TextIOWrapper(buffer, encoding=encoding))
    assert main(argv) == status
    for name in buffers:
        getattr(sys, name).flush()
    text = buffers[stream].getvalue().decode(encoding)
    assert text.strip() and "internal error" not in buffers["stderr"].getvalue().decode(encoding)
    assert "\\u" in text or "\\x" in text  # the characters it lacks, escaped
