"""Every drakevs block documents its ports: its class docstring's pydrake_system block lists each of them."""
import re

import pytest

from drakevs.config import Faults, RunConfig
from drakevs.loop import build_closed_loop
from drakevs.robots.arms import place_for_arm
from drakevs.scenarios import seed_task
from drakevs.scenarios.target_motion import TargetMotion
from dataclasses import replace


def drakevs_blocks(diagram):
    blocks = {}
    for system in diagram.GetSystems():
        if hasattr(system, "GetSystems"):  # a nested diagram
            blocks.update(drakevs_blocks(system))
        elif type(system).__module__.startswith("drakevs."):
            blocks[type(system)] = system
    return blocks


CONFIGS = {
    "free": (lambda: seed_task("seed2"), RunConfig(faults=Faults(latency_steps=2, hand_eye=(0.01, 0, 0, 0, 0, 0)))),
    "pnp": (lambda: seed_task("seed2"), RunConfig(pose="pnp")),
    "iiwa": (lambda: place_for_arm(seed_task("seed2"), "iiwa"), RunConfig(robot="iiwa")),
    "moving": (lambda: replace(seed_task("seed1"), target_motion=TargetMotion((0.01, 0, 0))), RunConfig()),
    "rendered": (lambda: seed_task("seed2"), RunConfig(vision="rendered")),
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_every_port_of_every_drakevs_block_is_in_its_docstring(name):
    make_task, config = CONFIGS[name]
    loop = build_closed_loop(make_task(), config)
    missing = []
    for cls, system in drakevs_blocks(loop.diagram).items():
        inputs, outputs = documented_ports(cls.__doc__ or "")
        missing += [f"{cls.__name__} input {system.get_input_port(i).get_name()}"
                    for i in range(system.num_input_ports()) if system.get_input_port(i).get_name() not in inputs]
        missing += [f"{cls.__name__} output {system.get_output_port(i).get_name()}"
                    for i in range(system.num_output_ports()) if system.get_output_port(i).get_name() not in outputs]
    assert not missing, missing


def documented_ports(doc: str):
    """The port names a `.. pydrake_system::` block lists under input_ports: and output_ports:."""
    lists = {"input_ports": set(), "output_ports": set()}
    if ".. pydrake_system::" not in doc:
        return lists["input_ports"], lists["output_ports"]
    block = doc.split(".. pydrake_system::", 1)[1]
    current = None
    for line in block.splitlines()[1:]:
        text = line.strip()
        if not text:
            if current is not None and lists[current]:
                current = None
            continue
        key = re.match(r"^(\w+):", text)
        if key and not text.startswith("- "):
            current = key.group(1) if key.group(1) in lists else None
            if key.group(1) not in lists and key.group(1) != "name":
                break
        elif text.startswith("- ") and current is not None:
            lists[current].add(text[2:].split(" (")[0].strip())
        elif current is None and lists["input_ports"] | lists["output_ports"]:
            break
    return lists["input_ports"], lists["output_ports"]
