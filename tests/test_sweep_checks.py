"""A sweep refuses, before any work and leaving no files, what `drakevs run` refuses; its options are checked."""
from pathlib import Path

import pytest

from drakevs.config import Faults, RunConfig
from drakevs.errors import BadInput
from drakevs.sweep import RUNS_FILE, read_runs, run_sweep

REPO = Path(__file__).resolve().parents[1]
SHORT = RunConfig(duration=0.1)
TINY_POINTS = """initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]
desired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]
object_points: [[0,0,0],[1.0e-7,0,0],[0,1.0e-7,0],[1.0e-7,1.0e-7,1.0e-7]]
"""


def _tiny_points_task(tmp_path):
    path = tmp_path / "pts_tiny.yaml"
    path.write_text(TINY_POINTS)
    return str(path)


def _moving_target_task(tmp_path):
    """examples/moving_target.yaml without its run: section (which a sweep would refuse first)."""
    path = tmp_path / "moving_target.yaml"
    path.write_text((REPO / "examples" / "moving_target.yaml").read_text().split("\nrun:")[0] + "\n")
    return str(path)


# (tasks, methods, engine, config, what the message names): each a run `drakevs run` refuses
REFUSED_RUNS = [
    pytest.param("moving", "ibvs", "batch", SHORT,
                 ("moving_target", "no moving targets"), id="moving-target-batch"),
    pytest.param("seed1", "2.5d", "diagram", SHORT.replace(reference_point=7), ("seed1", "reference_point"),
                 id="reference-point"),
    pytest.param("seed1", "ibvs", "batch", SHORT.replace(reference_point=6), ("seed1", "reference_point"),
                 id="reference-point-batch"),
    pytest.param("seed1,seed2", "ibvs,hybrid", "diagram", SHORT.replace(faults=Faults(occlusions=((9, 0.0, 1.0),))),
                 ("seed1", "faults.occlusions[0]"), id="occluded-point"),
    pytest.param("seed1", "ibvs", "batch", SHORT.replace(faults=Faults(occlusions=((6, 0.0, 1.0),))),
                 ("seed1", "faults.occlusions[0]"), id="occluded-point-batch"),
    pytest.param("tiny", "pbvs", "diagram", SHORT.replace(pose="pnp"), ("pts_tiny", "pose pnp", "PnP failed"),
                 id="pnp-on-the-desired-view"),
    pytest.param("seed1", "ibvs", "batch", SHORT.replace(pose="pnp"), ("batch engine",), id="pnp-batch"),
]


@pytest.mark.parametrize("tasks, methods, engine, config, named", REFUSED_RUNS)
def test_a_sweep_refuses_a_run_that_run_refuses_before_any_work(tmp_path, tasks, methods, engine, config, named):
    tasks = {"tiny": _tiny_points_task, "moving": _moving_target_task}.get(tasks, lambda _: tasks)(tmp_path)
    out = tmp_path / "out"
    with pytest.raises(BadInput) as refused:
        run_sweep(tasks, methods, out_dir=out, progress=False, engine=engine, config=config)
    message = str(refused.value)
    assert "\n" not in message
    for text in named:
        assert text in message, message
    assert not out.exists()


@pytest.mark.parametrize("options, named", [
    (["--tasks", "moving", "--engine", "batch"], "no moving targets"),
    (["--tasks", "seed1", "--methods", "2.5d", "--reference-point", "7"], "reference_point"),
    (["--tasks", "seed1", "--occlude", "9:0:1"], "faults.occlusions[0]"),
])
def test_the_sweep_command_refuses_them_with_exit_2_in_one_line_and_no_files(tmp_path, capsys, options, named):
    from drakevs.cli import main
    out = tmp_path / "out"
    options = [_moving_target_task(tmp_path) if option == "moving" else option for option in options]
    argv = ["sweep", "--methods", "ibvs", "--duration", "0.1", *options, "--out", str(out), "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and named in err, err
    assert not out.exists()



# ---------------------------------------------------------------- --scheduler and --workers

@pytest.mark.parametrize("address", ["tcp://[::1", "tcp://127.0.0.1:99999", "tcp://127.0.0.1", "http://127.0.0.1:8786",
                                     "tcp://:8786", "tcp://[::1]:x"])
def test_a_malformed_scheduler_address_is_refused_naming_it(address):
    pytest.importorskip("distributed")
    from drakevs.sweep import check_scheduler_reachable
    with pytest.raises(BadInput, match=r"^--scheduler .*expected an address tcp://host:port$"):
        check_scheduler_reachable(address)


def _server(kind):
    """A local server that is not a Dask scheduler: 'silent' accepts and never answers, 'http' answers HTTP."""
    import http.server
    import socket
    import threading
    if kind == "http":
        server = http.server.HTTPServer(("127.0.0.1", 0), http.server.BaseHTTPRequestHandler)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        return server.server_address[1], server.shutdown
    listener = socket.create_server(("127.0.0.1", 0))
    accepted = []
    threading.Thread(target=lambda: accepted.append(listener.accept()), daemon=True).start()
    return listener.getsockname()[1], listener.close


@pytest.mark.parametrize("kind", ["silent", "http"])
def test_a_server_that_is_not_a_dask_scheduler_is_refused_within_the_timeout(kind):
    pytest.importorskip("distributed")
    import time
    from drakevs.sweep import check_scheduler_reachable
    port, stop = _server(kind)
    try:
        start = time.perf_counter()
        with pytest.raises(BadInput, match=r"^--scheduler 'tcp://127\.0\.0\.1:\d+': no Dask scheduler"):
            check_scheduler_reachable(f"tcp://127.0.0.1:{port}", timeout=0.5)
        assert time.perf_counter() - start < 5.0
    finally:
        stop()


def test_the_sweep_command_refuses_a_non_dask_server_with_exit_2_and_no_files(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    import drakevs.sweep
    from drakevs.cli import main
    monkeypatch.setattr(drakevs.sweep, "SCHEDULER_CONNECT_TIMEOUT_S", 0.5)
    port, stop = _server("silent")
    out = tmp_path / "out"
    try:
        assert main(["sweep", "--tasks", "rotz-30", "--methods", "ibvs", "--duration", "0.1", "--engine", "batch",
                     "--out", str(out), "--scheduler", f"tcp://127.0.0.1:{port}", "--quiet"]) == 2
    finally:
        stop()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--scheduler" in err, err
    assert not out.exists()


@pytest.mark.parametrize("workers", ["1", "3"])
def test_workers_with_a_scheduler_are_refused(tmp_path, capsys, workers):
    from drakevs.cli import main
    out = tmp_path / "out"
    assert main(["sweep", "--tasks", "rotz-30", "--methods", "ibvs", "--duration", "0.1", "--out", str(out),
                 "--scheduler", "tcp://127.0.0.1:1", "--workers", workers]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--workers {workers} is only used without --scheduler" in err, err
    assert not out.exists()
    with pytest.raises(BadInput, match="workers"):
        run_sweep("rotz-30", "ibvs", out_dir=out, workers=int(workers) + 1, scheduler="tcp://127.0.0.1:1",
                  progress=False)


# ---------------------------------------------------------------- runs.csv: parsed as CSV, damage refused

# Names with quotes and commas (a task's name cannot hold a line end: Task refuses control characters and line
# separators, tests/test_task_file_inputs.py), which the CSV quotes.
ODD_NAMES = ['a,"b"', '"a"', "a,b,c", "a'b", '""', "ä, ü"]


def _named_tasks(names):
    import dataclasses
    from drakevs.scenarios import get_task
    return [dataclasses.replace(get_task("seed1"), name=name) for name in names]


def test_task_names_with_quotes_and_commas_survive_runs_csv_and_a_resume(tmp_path):
    tasks = _named_tasks(ODD_NAMES)
    summary = run_sweep(tasks, "ibvs", out_dir=tmp_path, progress=False, engine="batch", config=SHORT)
    assert summary[0]["runs"] == len(ODD_NAMES)
    assert sorted(r["task"] for r in read_runs(tmp_path / RUNS_FILE)) == sorted(ODD_NAMES)
    before = (tmp_path / RUNS_FILE).read_bytes()
    summary = run_sweep(tasks, "ibvs", out_dir=tmp_path, progress=False, engine="batch", config=SHORT)
    assert summary[0]["runs"] == len(ODD_NAMES)
    assert (tmp_path / RUNS_FILE).read_bytes() == before  # nothing run again, no duplicate rows


@pytest.mark.parametrize("tail", ['seed1,ibvs,free,batch,conv', '"a\nb",ibvs,free,batch,converged,', '"a\nb"\n',
                                  '"a\u2028b",ibvs'])
def test_a_half_written_last_record_is_dropped_even_inside_a_quoted_line_end(tmp_path, tail):
    tasks = _named_tasks(['a,"b"', "seed1"])
    run_sweep(tasks[:1], "ibvs", out_dir=tmp_path, progress=False, engine="batch", config=SHORT)
    with open(tmp_path / RUNS_FILE, "a", newline="") as f:
        f.write(tail)  # as an interruption mid-write leaves it
    assert [r["task"] for r in read_runs(tmp_path / RUNS_FILE)] == ['a,"b"']
    run_sweep(tasks, "ibvs", out_dir=tmp_path, progress=False, engine="batch", config=SHORT)
    assert [r["task"] for r in read_runs(tmp_path / RUNS_FILE)] == ['a,"b"', "seed1"]


def _damage(kind, path):
    if kind == "directory":
        path.unlink()
        path.mkdir()
    else:
        with open(path, "ab") as f:
            f.write({"invalid-utf8": b"\xff\xfe", "invalid-utf8-row": b"seed2,ibvs,\xe9\n"}[kind])


# A directory where runs.csv goes: refused with the other output names --out must take (drakevs.outputs).
@pytest.mark.parametrize("kind, named", [("invalid-utf8", " is damaged"), ("invalid-utf8-row", " is damaged"),
                                         ("directory", " exists and is a directory")])
def test_a_damaged_runs_csv_is_refused_on_resume_naming_out_and_changing_nothing(tmp_path, capsys, kind, named):
    from drakevs.cli import main
    out = tmp_path / "out"
    argv = ["sweep", "--tasks", "rotz-30", "--methods", "ibvs", "--duration", "0.1", "--engine", "batch",
            "--out", str(out), "--quiet"]
    assert main(argv) == 0
    _damage(kind, out / RUNS_FILE)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{out / RUNS_FILE}{named}" in err and "--out" in err, err
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


# ---------------------------------------------------------------- a resume compares the robot file's contents

def _robot_files(tmp_path):
    import shutil
    model = tmp_path / "arm.urdf"
    shutil.copy(REPO / "drakevs" / "robots" / "models" / "ur5e.urdf", model)
    description = tmp_path / "arm.yaml"
    # a name of its own: drakevs.robots.arms caches arms by their description's fields, not by its file
    description.write_text(f"name: {tmp_path.name}\nmodel: arm.urdf\nbase_frame: base_link\ncamera_parent: tool0\n"
                           "camera_offset: [0.0, 0.0, 0.05, 0.0, 0.0, 0.0]\n"
                           "desired_camera: [0.45, -0.2, 0.4, -1.5708, 0.0, -1.1]\nscale: 0.2\n")
    return description, model


def _a_finished_sweep_on(robot, out):
    """out holds one finished row on `robot` and the sweep.json a sweep of seed1 with SHORT would record."""
    import csv
    import json
    from drakevs.scenarios.benchmarks import get_task_set
    from drakevs.sweep import RUN_FIELDS, SETUP_FILE, sweep_setup
    out.mkdir()
    with open(out / RUNS_FILE, "w", newline="") as f:
        csv.writer(f).writerows([RUN_FIELDS, ["seed1", "pbvs", robot, "diagram", "converged"] +
                                 ["1"] * (len(RUN_FIELDS) - 5)])
    (out / SETUP_FILE).write_text(json.dumps(sweep_setup(get_task_set("seed1"), SHORT.replace(robot=robot),
                                                         "diagram")))


@pytest.mark.parametrize("edited", ["description", "model"])
def test_a_resume_with_an_edited_robot_file_is_refused_before_any_work(tmp_path, edited):
    description, model = _robot_files(tmp_path)
    robot = str(description)
    out = tmp_path / "out"
    _a_finished_sweep_on(robot, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    if edited == "description":
        description.write_text(description.read_text().replace("0.05, 0.0, 0.0, 0.0]", "0.15, 0.0, 0.0, 0.3]"))
    else:
        model.write_text(model.read_text() + "<!-- edited -->\n")
    with pytest.raises(BadInput, match=r"was written with other options: robot '.*\(the contents of its files\); use "
                                       r"a new --out$"):
        run_sweep("seed1", "pbvs", robot=robot, out_dir=out, progress=False, config=SHORT)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_resume_with_the_same_robot_file_runs_nothing_again(tmp_path):
    description, _ = _robot_files(tmp_path)
    out = tmp_path / "out"
    _a_finished_sweep_on(str(description), out)
    summary = run_sweep("seed1", "pbvs", robot=str(description), out_dir=out, progress=False, config=SHORT)
    assert summary[0]["runs"] == 1 and len(read_runs(out / RUNS_FILE)) == 1


# ---------------------------------------------------------------- a task file's run: and robot: sections

POSES = "initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]\ndesired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]\n"
ROBOT_SECTION = (f"robot:\n  model: {REPO / 'drakevs' / 'robots' / 'models' / 'ur5e.urdf'}\n  base_frame: base_link\n"
                 "  camera_parent: tool0\n  desired_camera: [0.45, -0.2, 0.4, -1.5708, 0.0, -1.1]\n")


@pytest.mark.parametrize("section, named", [
    ("run: {gain: 3.0}\n", "run.gain is 3, but the sweep runs 0.5"),
    ("run: {duration: 0.4, method: ibvs}\n", "run.duration is 0.4, but the sweep runs 0.1"),
    ("run: {faults: {pixel_noise_px: 2.0}}\n", "run.faults.pixel_noise_px is 2, but the sweep runs 0"),
    ("run: {weights: {sigma_d: 10}}\n", "run.weights.sigma_d is 10, but the sweep runs 30"),
    ("run: {robot: iiwa}\n", "run.robot is iiwa, but the sweep runs free"),
    (ROBOT_SECTION, "robot: section; give the arm as --robot"),
])
@pytest.mark.parametrize("listed", [False, True])
def test_a_task_file_section_a_sweep_would_ignore_is_refused_naming_file_and_field(tmp_path, section, named, listed):
    task_file = tmp_path / "task.yaml"
    task_file.write_text(POSES + section)
    spec = str(task_file)
    if listed:  # inside a task list, next to a named task
        (tmp_path / "list.yaml").write_text("tasks: [seed1, task.yaml]\n")
        spec = str(tmp_path / "list.yaml")
    out = tmp_path / "out"
    with pytest.raises(BadInput) as refused:
        run_sweep(spec, "ibvs", out_dir=out, progress=False, engine="batch", config=SHORT)
    assert str(refused.value) == (f"task file {task_file}: " + str(refused.value).split(": ", 1)[1])
    assert named in str(refused.value) and "\n" not in str(refused.value)
    assert not out.exists()


def test_a_run_section_that_matches_the_sweeps_options_is_accepted(tmp_path):
    task_file = tmp_path / "task.yaml"
    task_file.write_text(POSES + "run: {method: hybrid, gain: 0.5, duration: 0.1, faults: {seed: 0}}\n")
    summary = run_sweep(str(task_file), "ibvs,pbvs", out_dir=tmp_path / "out", progress=False, engine="batch",
                        config=SHORT)
    assert [s["runs"] for s in summary] == [1, 1]


@pytest.mark.parametrize("desired_camera", ["[50.0, 0.0, 0.4, -1.5708, 0.0, -1.1]", "[0.0, 0.0, -5.0, 0.0, 0.0, 0.0]"])
def test_an_arm_whose_desired_camera_pose_is_out_of_reach_is_refused_before_any_work(tmp_path, desired_camera):
    description, _ = _robot_files(tmp_path)
    description.write_text(description.read_text().replace("[0.45, -0.2, 0.4, -1.5708, 0.0, -1.1]", desired_camera))
    out = tmp_path / "out"
    with pytest.raises(BadInput, match=r"^robot .*arm\.yaml: its desired camera pose, where the sweep's tasks have "
                                       r"their goal, is unreachable \(solve_camera_ik: .*\)$"):
        run_sweep("seed1,seed2", "ibvs,pbvs", robot=str(description), out_dir=out, progress=False, config=SHORT)
    assert not out.exists()
