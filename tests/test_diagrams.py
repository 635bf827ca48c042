"""The block diagram names every block of the loop, and the CLI writes it or fails in one line."""
import shutil

import pytest

from drakevs.cli import main
from drakevs.config import MAX_DIAGRAM_DEPTH, RunConfig
from drakevs.diagrams import closed_loop_dot, write_diagram
from drakevs.errors import BadInput
from drakevs.scenarios.tasks import seed_task

BLOCKS = ("camera_model", "feature_extractor", "pose_estimator", "weight_computer", "hybrid_controller",
          "free_camera")

needs_dot = pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz `dot` is not installed")


@needs_dot
def test_rendered_svg_names_every_block_of_the_free_camera_loop(tmp_path):
    dot_path, svg_path = write_diagram(seed_task("seed2"), RunConfig(), tmp_path)
    svg = svg_path.read_text()
    assert svg.lstrip().startswith(("<?xml", "<svg"))
    for block in BLOCKS:
        assert f"name={block}" in svg, block
    assert "log_" not in svg  # log sinks are bookkeeping, hidden by default
    assert dot_path.read_text().startswith("digraph")


def test_loggers_are_drawn_on_request_and_edges_to_them_go_with_them():
    task, config = seed_task("seed1"), RunConfig()
    full = closed_loop_dot(task, config, loggers=True)
    lean = closed_loop_dot(task, config)
    assert "name=log_run" in full and "name=log_run" not in lean
    assert lean.count("->") < full.count("->")
    # Every edge that remains joins two nodes that remain.
    import re
    nodes = set(re.findall(r"^(s\d+) \[", lean, re.M))
    for a, b in re.findall(r"^(s\d+):\S+ -> (s\d+):", lean, re.M):
        assert {a, b} <= nodes


@needs_dot
def test_cli_diagram_writes_dot_and_svg(tmp_path, capsys):
    assert main(["diagram", "--robot", "free", "--task", "seed1", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "closed_loop_free_ideal.svg").stat().st_size > 1000
    assert (tmp_path / "closed_loop_free_ideal.dot").exists()


def test_cli_diagram_without_dot_fails_in_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert main(["diagram", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "dot" in err
    assert not (tmp_path / "d").exists()


def test_cli_diagram_of_an_unbuilt_loop_fails_in_one_line(tmp_path, capsys, monkeypatch):
    import drakevs.loop

    def not_yet(task, config):
        raise NotImplementedError("robot 'iiwa' is not wired yet\nsecond line")

    monkeypatch.setattr(drakevs.loop, "build_closed_loop", not_yet)
    assert main(["diagram", "--robot", "iiwa", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not wired yet" in err


def test_the_deepest_max_depth_expands_every_level():
    task, config = seed_task("seed1"), RunConfig()
    deepest, deep, flat = (closed_loop_dot(task, config, max_depth=d) for d in (MAX_DIAGRAM_DEPTH, 50, 0))
    assert deepest.count("subgraph") == deep.count("subgraph") > flat.count("subgraph")
    assert len(deepest.splitlines()) == len(deep.splitlines())


@pytest.mark.parametrize("depth", [-1, MAX_DIAGRAM_DEPTH + 1, 3_000_000_000, 10**30, 1.5, True, "2"], ids=repr)
def test_a_max_depth_outside_a_c_int_is_bad_input(depth):
    with pytest.raises(BadInput, match="max_depth"):
        closed_loop_dot(seed_task("seed1"), RunConfig(), max_depth=depth)
