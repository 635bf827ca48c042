"""Tasks as data: the seed tasks, canonical and random tasks, and task files."""
import os

from drakevs.errors import BadInput, shown
from drakevs.scenarios.tasks import SEED_TASKS, Task, seed_task  # noqa: F401


def get_task(name: str) -> Task:
    """A task by name (seed1, seed2) or from a YAML task file (path ending in .yaml / .yml)."""
    if not isinstance(name, (str, os.PathLike)):  # a list is not even hashable
        raise BadInput(f"unknown task {shown(name)}; expected seed1, seed2 or a .yaml task file")
    if name in SEED_TASKS:
        return seed_task(name)
    if str(name).endswith((".yaml", ".yml")):
        from drakevs.scenarios.files import load_task_file
        return load_task_file(name)
    raise BadInput(f"unknown task {shown(name)}; expected seed1, seed2 or a .yaml task file")
