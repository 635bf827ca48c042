"""Output paths: checked and created before the work; a command that fails or is interrupted leaves nothing it
wrote (a sweep keeps its finished rows)."""
import json

import pytest

import drakevs.run_files
import drakevs.runner
from drakevs.cli import EXIT_INTERRUPTED, main
from drakevs.errors import BadInput
from drakevs.outputs import OutputPlan


def _tree(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def test_a_run_interrupted_while_writing_leaves_no_partial_files(tmp_path, capsys, monkeypatch):
    real_write = drakevs.runner.Result.write

    def write_then_interrupt(self, out_dir):
        (out_dir / "log.csv.partial").write_text("t,x\n0,")  # half a log, as a Ctrl-C mid-write leaves it
        raise KeyboardInterrupt

    monkeypatch.setattr(drakevs.runner.Result, "write", write_then_interrupt)
    out = tmp_path / "deep" / "out"
    assert main(["run", "--duration", "0.1", "--out", str(out), "--html", str(tmp_path / "r.html")]) == EXIT_INTERRUPTED
    assert _tree(tmp_path) == []  # the directories it made are gone too
    monkeypatch.setattr(drakevs.runner.Result, "write", real_write)


def test_a_failure_after_writing_removes_what_this_command_wrote_but_not_older_files(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("the user's own file, older than the command\n")
    with pytest.raises(RuntimeError):
        with OutputPlan() as outputs:
            d = outputs.directory(out)
            (d / "result.json").write_text("{}")
            (d / "figures").mkdir()
            (d / "figures" / "a.png").write_bytes(b"png")
            raise RuntimeError("a bug half-way")
    assert _tree(tmp_path) == ["out", "out/notes.txt"]


def test_a_sweep_plan_keeps_runs_csv(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with OutputPlan(keep={"runs.csv"}) as outputs:
            d = outputs.directory(tmp_path / "sweep")
            (d / "runs.csv").write_text("task\nseed1\n")
            (d / "summary.md.partial").write_text("# half")
            raise KeyboardInterrupt
    assert _tree(tmp_path) == ["sweep", "sweep/runs.csv"]


def test_paths_are_checked_before_the_simulation(tmp_path, capsys, monkeypatch):
    def no_simulation(*args, **kwargs):
        raise AssertionError("the simulation ran before the output paths were checked")

    monkeypatch.setattr(drakevs.runner, "run", no_simulation)
    (tmp_path / "file").write_text("x")
    for extra in (["--out", str(tmp_path / "file")], ["--html", str(tmp_path)],
                  ["--out", str(tmp_path / "o"), "--html", str(tmp_path / "file" / "r.html")]):
        assert main(["run", "--duration", "0.1"] + extra) == 2, capsys.readouterr().err
    assert _tree(tmp_path) == ["file"]


def test_a_good_run_writes_whole_files_only(tmp_path, capsys):
    out = tmp_path / "a" / "b"
    assert main(["run", "--duration", "0.2", "--out", str(out), "--json"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert {"log.csv", "result.json"} <= set(names) and not [n for n in names if n.endswith(".partial")]
    assert json.loads((out / "result.json").read_text())["task"] == "seed2"


def test_the_api_check_names_the_option():
    from drakevs.outputs import check_output_directory
    with pytest.raises(BadInput, match="--out is empty"):
        check_output_directory("")


@pytest.mark.parametrize("name", ["replay.html", "log.html", "task.yaml.html"])
def test_a_replay_page_beside_the_run_files_and_the_task_file_is_written(tmp_path, name):
    task = tmp_path / "task.yaml"
    task.write_text("initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]\n"
                    "desired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]\n")
    out = tmp_path / "out"
    assert main(["run", "--task", str(task), "--duration", "0.1", "--out", str(out), "--html", str(out / name)]) == 0
    assert (out / name).stat().st_size > 1000 and (out / "log.csv").exists()


# --- Result.write(path): a bad path is BadInput naming it, before anything is written; a failure leaves nothing

class _Log:
    """A stand-in for a RunLog: Result.write only asks it to write its csv."""

    def write_csv(self, path):
        path.write_text("t\n0.0\n")


def _result(**changes):
    from drakevs.config import RunConfig
    from drakevs.scenarios import seed_task
    fields = dict(task="seed1", method="hybrid", robot="free", status="converged", metrics={"final_error_px": 0.5},
                  wall_time_s=1.0, sim_time_s=2.0, log=_Log(), scene=seed_task("seed1"), config=RunConfig())
    return drakevs.runner.Result(**{**fields, **changes})


_BAD_PATHS = {
    "empty": lambda tmp: "", "blank": lambda tmp: "  ", "none": lambda tmp: None, "int": lambda tmp: 5,
    "bytes": lambda tmp: bytes(tmp / "out"), "list": lambda tmp: [str(tmp / "out")],
    "existing-file": lambda tmp: tmp / "file", "existing-file-str": lambda tmp: str(tmp / "file"),
    "below-a-file": lambda tmp: tmp / "file" / "out", "deep-below-a-file": lambda tmp: tmp / "file" / "a" / "b",
    "nul": lambda tmp: str(tmp / "a\0b"), "nul-in-parent": lambda tmp: tmp / "a\0b" / "out",
    "nul-only": lambda tmp: "\0", "name-too-long": lambda tmp: tmp / ("x" * 300),
    "path-too-long": lambda tmp: tmp.joinpath(*["d" * 200] * 30),
}


@pytest.mark.parametrize("kind", list(_BAD_PATHS))
def test_result_write_refuses_a_path_that_cannot_be_a_directory(tmp_path, kind, monkeypatch):
    """Raw OSError/TypeError/ValueError once, and "" wrote into the current directory: BadInput in one line naming
    out_dir and the path, and nothing written anywhere (the current directory included)."""
    from drakevs.errors import shown, shown_path
    (tmp_path / "file").write_text("the user's\n")
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    path = _BAD_PATHS[kind](tmp_path)
    with pytest.raises(BadInput) as err:
        _result().write(path)
    message = str(err.value)
    assert "\n" not in message and len(message) <= 500 and "out_dir" in message, message
    if isinstance(path, (str, type(tmp_path))) and str(path).strip():
        assert shown_path(path)[:100] in message, message
    elif not isinstance(path, str):
        assert shown(path)[:40] in message, message
    assert _tree(tmp_path) == ["cwd", "file"] and (tmp_path / "file").read_text() == "the user's\n"


def test_result_write_into_a_directory_without_permission_is_bad_input(tmp_path):
    import os
    if os.geteuid() == 0:
        pytest.skip("root writes into a read-only directory (the simulated case below runs as root too)")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        for path in (locked, locked / "deep" / "out"):
            with pytest.raises(BadInput, match="out_dir .*locked.*: cannot write there"):
                _result().write(path)
        assert _tree(tmp_path) == ["locked"]
    finally:
        locked.chmod(0o755)


@pytest.mark.parametrize("where", ["probe", "mkdir"])
def test_result_write_where_the_system_refuses_to_write_is_bad_input_and_makes_no_directory(tmp_path, monkeypatch,
                                                                                               where):
    """A permission error (simulated: the tests may run as root) on creating the directory or on writing into
    it: BadInput naming the path; the directories made for it are gone again."""
    import pathlib

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    if where == "probe":
        monkeypatch.setattr(OutputPlan, "_probe", refuse)
    else:
        monkeypatch.setattr(pathlib.Path, "mkdir", refuse)
    out = tmp_path / "a" / "b"
    with pytest.raises(BadInput, match=r"out_dir .*a/b: cannot write there \(Permission denied\)"):
        _result().write(out)
    assert _tree(tmp_path) == []


def test_result_write_makes_a_deep_tree_and_whole_files_only(tmp_path):
    out = tmp_path / "a" / "b" / "c"
    _result().write(str(out))
    assert sorted(p.name for p in out.iterdir()) == ["log.csv", "result.json", "setup.json"]
    assert json.loads((out / "result.json").read_text())["metrics"] == {"final_error_px": 0.5}


@pytest.mark.parametrize("missing", [("log",), ("scene",), ("config",), ("log", "scene"), ("log", "config")])
def test_result_write_over_an_earlier_run_leaves_none_of_its_files_this_result_lacks(tmp_path, missing):
    """A result without a log, a task or a config written where another run was: that run's log.csv or
    setup.json goes (Result.read would pair it with this result), result.json is this one's."""
    out = tmp_path / "run"
    _result(metrics={"final_error_px": 9.0}).write(out)
    _result(**dict.fromkeys(missing)).write(out)
    expected = {"result.json"} | ({"log.csv"} if "log" not in missing else set()) | (
        {"setup.json"} if not {"scene", "config"} & set(missing) else set())
    assert {p.name for p in out.iterdir()} == expected
    assert json.loads((out / "result.json").read_text())["metrics"] == {"final_error_px": 0.5}


@pytest.mark.parametrize("failure", [OSError(28, "No space left on device"), KeyboardInterrupt(),
                                     RuntimeError("a bug")], ids=["disk-full", "interrupt", "bug"])
@pytest.mark.parametrize("fails_in", ["log", "setup", "result"])
@pytest.mark.parametrize("earlier_run", [False, True])
def test_result_write_failing_part_way_leaves_no_partial_files_and_an_earlier_run_as_it_was(
        tmp_path, monkeypatch, failure, fails_in, earlier_run):
    """Any file failing (the disk, Ctrl-C, a bug): the exception itself propagates (the command line reports a
    machine error or an interrupt), no *.partial is left, the directories made for it are removed, and the files
    of an earlier run in the directory keep their content (none is replaced until all are written)."""
    out = tmp_path / "deep" / "run"
    if earlier_run:
        _result(metrics={"final_error_px": 9.0}).write(out)
    before = {p.name: p.read_bytes() for p in out.iterdir()} if earlier_run else {}

    def fail(*args, **kwargs):
        raise failure

    target = {"log": (_Log, "write_csv"), "setup": (drakevs.run_files, "setup_text"),
              "result": (drakevs.runner.Result, "to_json")}[fails_in]
    monkeypatch.setattr(*target, fail)
    with pytest.raises(type(failure)):
        _result().write(out)
    if earlier_run:
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    else:
        assert _tree(tmp_path) == []
