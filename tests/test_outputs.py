"""Output paths: checked and created before the work; a command that fails or is interrupted leaves nothing it
wrote (a sweep keeps its finished rows)."""
import json

import pytest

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
