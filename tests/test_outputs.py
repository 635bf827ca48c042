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


def _failing_command(tmp_path, user_file: str, writes, failure=None):
    """tmp_path/out holding the user's `user_file`, then a command that plans out, calls writes(out) and fails
    with `failure` (a RuntimeError by default); returns out."""
    failure = RuntimeError("a bug half-way") if failure is None else failure
    out = tmp_path / "out"
    out.mkdir()
    (out / user_file).write_text("the user's own, older than the command\n")
    with pytest.raises(type(failure)):
        with OutputPlan() as outputs:
            writes(outputs.directory(out))
            raise failure
    return out


def test_a_failure_after_writing_removes_what_this_command_wrote_but_not_older_files(tmp_path):
    def writes(d):
        (d / "result.json").write_text("{}")
        (d / "figures").mkdir()
        (d / "figures" / "a.png").write_bytes(b"png")
    _failing_command(tmp_path, "notes.txt", writes)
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


# --- outputs that exist and are not regular files: refused up front, never renamed over (A1, F1); names too long
# for the file system: refused up front (F2)

def _no_work(monkeypatch):
    """Every command's work raises: a check that comes after it fails the test."""
    def work(*args, **kwargs):
        raise AssertionError("the command did its work before checking its output paths")

    import drakevs.compare
    import drakevs.diagrams
    import drakevs.report
    import drakevs.stability_map
    import drakevs.sweep
    for module, name in ((drakevs.runner, "run"), (drakevs.compare, "compare"), (drakevs.report, "make_report"),
                         (drakevs.sweep, "run_sweep"), (drakevs.compare, "demo"),
                         (drakevs.stability_map, "stability_map"), (drakevs.diagrams, "write_diagram")):
        monkeypatch.setattr(module, name, work)


def _special(path, kind):
    """Make `path` an entry that is not a regular file (or, for "dir", a directory where a file goes)."""
    import os
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "dir":
        path.mkdir()
        (path / "inside.txt").write_text("the user's\n")
    elif kind == "dangling-link":
        path.symlink_to(path.parent / "nowhere")
    elif kind == "link-to-fifo":
        os.mkfifo(path.parent / "the-fifo")
        path.symlink_to(path.parent / "the-fifo")
    return os.lstat(path)


SPECIAL_KINDS = ["fifo", "dir", "dangling-link", "link-to-fifo"]


@pytest.mark.parametrize("kind", SPECIAL_KINDS)
@pytest.mark.parametrize("name", ["r.html", "log.csv", "result.json"])  # beside the run's files too
def test_an_html_target_that_is_not_a_regular_file_is_refused_and_left_as_it_was(tmp_path, capsys, monkeypatch, kind,
                                                                                 name):
    import os
    _no_work(monkeypatch)
    target = tmp_path / name
    before = _special(target, kind)
    assert main(["run", "--duration", "0.1", "--html", str(target)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--html" in err and name in err, err
    after = os.lstat(target)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]


@pytest.mark.parametrize("kind", ["fifo", "dir"])
def test_an_html_partial_temporary_that_is_not_a_regular_file_is_refused(tmp_path, capsys, monkeypatch, kind):
    _no_work(monkeypatch)
    _special(tmp_path / "r.html.partial", kind)
    assert main(["run", "--duration", "0.1", "--html", str(tmp_path / "r.html")]) == 2
    assert "--html" in capsys.readouterr().err and not (tmp_path / "r.html").exists()


@pytest.mark.parametrize("kind", SPECIAL_KINDS)
def test_write_replay_html_refuses_a_path_that_is_not_a_regular_file(tmp_path, kind):
    from drakevs.replay import write_replay_html
    _special(tmp_path / "r.html", kind)
    with pytest.raises(BadInput, match=r"^path:? .*r\.html (exists and )?is"):
        write_replay_html(None, None, tmp_path / "r.html")  # refused before the task or result is looked at


# (command, its options, a name it writes into --out); `--out` is added
_COMMAND_OUTPUTS = [
    *((["run", "--duration", "0.1"], name) for name in ("log.csv", "result.json", "setup.json")),
    *((["compare", "--duration", "0.1"], name) for name in ("metrics.md", "metrics.csv", "errors.png", "runs")),
    *((["report", "--duration", "0.1"], name) for name in ("report.md", "report.html", "stability.json", "log.csv",
                                                           "figures")),
    *((["report", "--duration", "0.1", "--map", "gain", "depth_scale"], name) for name in ("map.md", "map.png")),
    *((["sweep", "--tasks", "seed"], name) for name in ("runs.csv", "summary.md", "sweep.json")),
    *((["diagram"], name) for name in ("closed_loop_free_ideal.svg",)),
    *((["demo"], name) for name in ("replay.html", "seed1", "seed2/metrics.md")),
]


_DIRECTORY_OUTPUTS = ("runs", "figures", "seed1")  # names the commands write as directories
_TAKEN = [(argv, name, kind) for argv, name in _COMMAND_OUTPUTS
          for kind in (("file", "fifo") if name in _DIRECTORY_OUTPUTS else ("dir", "fifo"))]


@pytest.mark.parametrize("argv,name,kind", _TAKEN, ids=lambda x: "-".join(x) if isinstance(x, list) else x)
def test_an_output_name_taken_by_another_kind_of_entry_is_refused_before_the_work(tmp_path, capsys, monkeypatch, argv,
                                                                                  name, kind):
    import os
    _no_work(monkeypatch)
    out = tmp_path / "out"
    target = out / name
    target.parent.mkdir(parents=True)
    if kind == "file":
        target.write_text("x")
    else:
        _special(target, kind)
    before = _tree(tmp_path)
    mode = os.lstat(target).st_mode
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and name in err, err
    assert _tree(tmp_path) == before and os.lstat(target).st_mode == mode


@pytest.mark.parametrize("html", ["b" * 300 + ".html", "b" * 250 + ".html", "d" * 300 + "/r.html"])
def test_an_html_name_too_long_for_the_file_system_is_refused_before_the_work(tmp_path, capsys, monkeypatch, html):
    _no_work(monkeypatch)
    assert main(["run", "--duration", "0.1", "--html", str(tmp_path / html)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("drakevs: error: --html ") and "255" in err, err
    assert _tree(tmp_path) == []


def test_an_html_path_longer_than_a_path_may_be_is_refused(tmp_path, capsys, monkeypatch):
    _no_work(monkeypatch)
    html = tmp_path.joinpath(*["d" * 200] * 25, "r.html")  # every name fits; the whole path does not
    assert main(["run", "--duration", "0.1", "--html", str(html)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("drakevs: error: --html ") and "path may have" in err, err
    assert _tree(tmp_path) == []


# --- a failed command deletes only what it wrote itself (A2): not the user's files, older or written meanwhile

def _foreign_write(code):
    """Run `code` in another process: a write this command did not make (the user's, or another program's)."""
    import subprocess
    import sys
    subprocess.run([sys.executable, "-c", code], check=True)


_FOREIGN = {  # what another process does to out/ while the command runs
    "edits an older file": "open('out/notes.md', 'a').write('edited\\n')",
    "rewrites an older file": "open('out/notes.md', 'w').write('new\\n')",
    "writes a new file": "open('out/mine.txt', 'w').write('mine\\n')",
    "writes a run's name": "open('out/result.json', 'w').write('{}')",
    "writes below": "import os; os.makedirs('out/sub/deeper'); open('out/sub/deeper/mine.csv', 'w').write('x')",
    "makes an empty directory": "import os; os.mkdir('out/empty')",
    "writes a .partial": "open('out/theirs.partial', 'w').write('x')",
}


def _own_writes(d):
    """This command's writes into d, by each way drakevs writes: every one must be undone."""
    import os
    (d / "result.json.partial").write_text("{")
    os.replace(d / "result.json.partial", d / "log.csv")
    with open(d / "metrics.csv", "w") as f:
        f.write("a,b\n")
    (d / "runs" / "01-ibvs").mkdir(parents=True)
    (d / "runs" / "01-ibvs" / "result.json").write_bytes(b"{}")
    os.rename(d / "runs", d / "runs2")  # a staged directory swapped in: its files stay recorded
    fd = os.open(d / "fd.dot", os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.close(fd)
    with open(d / "appended.csv", "a") as f:  # new: made by this command
        f.write("x\n")


@pytest.mark.parametrize("failure", [RuntimeError("a bug half-way"), KeyboardInterrupt(), BadInput("late")])
@pytest.mark.parametrize("foreign", list(_FOREIGN))
def test_a_failed_command_deletes_only_the_files_it_wrote(tmp_path, monkeypatch, foreign, failure):
    monkeypatch.chdir(tmp_path)

    def writes(d):
        _own_writes(d)
        _foreign_write(_FOREIGN[foreign])
    _failing_command(tmp_path, "notes.md", writes, failure)
    expected = {"edits an older file": ["out/notes.md"], "rewrites an older file": ["out/notes.md"],
                "writes a new file": ["out/mine.txt", "out/notes.md"],
                "writes a run's name": ["out/notes.md", "out/result.json"],
                "writes below": ["out/notes.md", "out/sub", "out/sub/deeper", "out/sub/deeper/mine.csv"],
                "makes an empty directory": ["out/empty", "out/notes.md"],
                "writes a .partial": ["out/notes.md", "out/theirs.partial"]}[foreign]
    assert _tree(tmp_path) == ["out", *expected]


def test_a_file_this_command_only_appended_to_is_kept(tmp_path):
    def writes(d):
        with open(d / "journal.txt", "a") as f:
            f.write("appended\n")
    out = _failing_command(tmp_path, "journal.txt", writes)
    assert (out / "journal.txt").exists()


def test_a_plan_records_nothing_outside_its_directories_nor_after_its_block(tmp_path):
    (tmp_path / "out").mkdir()
    elsewhere = tmp_path / "cache.json"
    with pytest.raises(RuntimeError):
        with OutputPlan() as outputs:
            outputs.directory(tmp_path / "out")
            elsewhere.write_text("{}")  # a cache written meanwhile, outside --out
            raise RuntimeError
    assert elsewhere.exists()
    plan = OutputPlan()
    with plan:
        d = plan.directory(tmp_path / "out")
    (d / "later.csv").write_text("x")  # after the block: not this command's
    plan.clean_up()
    assert (d / "later.csv").exists()


def test_an_interrupted_run_keeps_the_users_files_in_its_out(tmp_path, capsys, monkeypatch):
    """The probe's case: the user's file in --out, older and edited meanwhile, and one written meanwhile."""
    out = tmp_path / "victim"
    (out / "sub").mkdir(parents=True)
    (out / "notes.md").write_text("old\n")

    def run_then_interrupt(task, config):
        _foreign_write(f"open({str(out / 'sub' / 'mine.txt')!r}, 'w').write('mine'); "
                       f"open({str(out / 'notes.md')!r}, 'a').write('edited')")
        (out / "log.csv.partial").write_text("t\n")  # this command's own half-written file
        raise KeyboardInterrupt

    monkeypatch.setattr(drakevs.runner, "run", run_then_interrupt)
    assert main(["run", "--duration", "0.1", "--out", str(out)]) == EXIT_INTERRUPTED
    assert _tree(tmp_path) == ["victim", "victim/notes.md", "victim/sub", "victim/sub/mine.txt"]
    assert (out / "notes.md").read_text() == "old\nedited"


def test_a_file_not_written_by_the_command_renamed_over_one_it_wrote_is_kept(tmp_path):
    import os

    def writes(d):
        (d / "mine.txt").write_text("this command's\n")
        os.replace(d / "theirs.txt", d / "mine.txt")  # the name now holds the user's content
    out = _failing_command(tmp_path, "theirs.txt", writes)
    assert (out / "mine.txt").read_text() == "the user's own, older than the command\n"
