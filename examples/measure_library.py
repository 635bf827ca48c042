"""The numbers of examples/measurements/library.md: on seed task 2, the largest pixel difference over the whole
trajectory between run() and (a) a user's own diagram around add_visual_servo, (b) a plain Python loop around
drakevs.VisualServo (the two test scenes of tests/test_add_visual_servo.py and tests/test_visual_servo.py)."""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from pydrake.geometry import Meshcat  # noqa: E402

from test_add_visual_servo import users_diagram_pixels  # noqa: E402
from test_visual_servo import servo_loop  # noqa: E402
from drakevs import VisualServo  # noqa: E402
from drakevs.config import RunConfig  # noqa: E402
from drakevs.runner import run  # noqa: E402
from drakevs.scenarios import get_task  # noqa: E402

task = get_task("seed2")
meshcat = Meshcat()
print("| method | status | steps | own diagram vs run() (px) | VisualServo loop vs run() (px) |")
print("|---|---|---|---|---|")
for method in ("hybrid", "kc2011", "pbvs", "ibvs", "2.5d", "hybrid-ibvs", "hybrid-pbvs"):
    reference = run(task, RunConfig(method=method))
    steps = reference.log.n_steps
    d_diagram = np.nanmax(np.abs(users_diagram_pixels(task, method, meshcat)[:steps] - reference.log.pixels))
    pixels_des, Z_des = task.view(task.X_WC_desired)
    loop = servo_loop(task, VisualServo(method, pixels_des, Z_des, gain=0.5), steps)
    d_loop = np.nanmax(np.abs(loop - reference.log.pixels))
    print(f"| {method} | {reference.status} | {steps} | {d_diagram:.1e} | {d_loop:.1e} |")
