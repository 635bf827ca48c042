"""Where a task stands in front of a robot: the scene scaled by s and placed so the arm can do it
(docs/conventions.md, "Scaled scenes")."""
from __future__ import annotations

import numpy as np

from drakevs.core.se3 import inverse
from drakevs.scenarios.tasks import Task

# The seed scene spans ~2.2 m of camera travel at 1.5–3 m from the object; the iiwa reaches ~1 m from its
# shoulder. At 0.2 the travel is 0.45 m and every seed path keeps ≥ 0.2 rad of margin on every joint.
IIWA_SCALE = 0.2


# Desired camera pose in the robot world: in front of the arm, looking along the robot's +x with the image's
# "down" pointing down, so the seed scene's horizontal motions stay horizontal in the robot's workspace.
# Chosen by a grid search for the largest joint margin at both seed tasks' start and goal (0.62 rad).
IIWA_DESIRED_CAMERA_POSITION = np.array([0.80, 0.25, 0.75])
IIWA_DESIRED_CAMERA_ROTATION = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # columns x, y, z


def iiwa_desired_camera_pose() -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = IIWA_DESIRED_CAMERA_ROTATION
    X[:3, 3] = IIWA_DESIRED_CAMERA_POSITION
    return X


def place_for_iiwa(task: Task, scale: float = IIWA_SCALE) -> Task:
    """The task scaled by `scale`, with its desired camera pose at `iiwa_desired_camera_pose()`.

    A task that already carries a robot placement (scale ≠ 1 or X_RW ≠ I, e.g. from a task file) is kept.
    """
    return place_for_robot(task, scale, iiwa_desired_camera_pose())


def place_for_robot(task: Task, scale: float, X_RCdes: np.ndarray) -> Task:
    """The task scaled by `scale`, its desired camera pose at X_RCdes in the robot's world (a task that already
    carries a placement is kept)."""
    if task.scale != 1.0 or not np.allclose(task.X_RW, np.eye(4)):
        return task
    scaled = task.scaled(scale)
    return scaled.scaled(1.0, X_RW=np.asarray(X_RCdes, dtype=float) @ inverse(scaled.X_WC_desired))
