"""Tasks as data: the seed tasks, canonical and random tasks, and task files."""
from drakevs.scenarios.tasks import Task, seed_task, SEED_TASKS, get_task  # noqa: F401
