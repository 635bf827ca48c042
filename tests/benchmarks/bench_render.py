"""Time the rendered vision pipeline at 640x480: Drake render (RenderEngineVtk), marker detection, PnP.

Plain script: python3 tests/benchmarks/bench_render.py [--frames 100]
The camera moves every frame (a small orbit around the task-1 initial pose), so every render is a real
render and not a cache hit. The budget for the 30 Hz closed loop is 33 ms per frame on one core: run with LP_NUM_THREADS=1 to keep
Mesa's software rasteriser (llvmpipe, used by RenderEngineVtk headless) on one thread.
"""

import argparse
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drakevs.systems import rendering as render
from drakevs.vision.markers import default_colors, detect_markers
from drakevs.vision.pnp import estimate_pose

POINTS_O = np.array(
    [[0, 0, 0], [0.25, 0.25, 0], [-0.25, 0.25, 0], [-0.25, -0.25, 0], [-0.25, 0.25, -0.2], [-0.2, -0.2, 0.1]]
)
K = np.array([[1000.0, 0, 320.0], [0, 1000.0, 240.0], [0, 0, 1]])


class PoseSource(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareStateOutputPort("X_WC", self.DeclareAbstractState(AbstractValue.Make(RigidTransform())))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=100)
    args = ap.parse_args()

    # Seed scene: X_WO = row (0, 0, 0, 0, 0, -1.57) is Rx(-1.57); camera row (0, -1.7, 0, 0, 0, -1.57) likewise.
    X_WO = RigidTransform(RollPitchYaw(-1.57, 0, 0), [0, 0, 0])
    X_WC0 = RigidTransform(RollPitchYaw(-1.57, 0, 0), [0, -1.7, 0])
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    render.add_marker_object(scene_graph, scene_graph.RegisterSource("object"), X_WO, POINTS_O)
    source = builder.AddSystem(PoseSource())
    port, sensor = render.add_rendered_camera(builder, scene_graph, (1000, 1000, 320, 240, 640, 480), source.get_output_port(0))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    src_ctx = source.GetMyContextFromRoot(ctx)
    sensor_ctx = sensor.GetMyContextFromRoot(ctx)
    colors = default_colors(6)

    def pose(k):
        a = 0.05 * np.sin(0.1 * k)
        return X_WC0 @ RigidTransform(RollPitchYaw(0.3 * a, -0.3 * a, a), [0.2 * a, -0.2 * a, 0.5 * a])

    src_ctx.get_mutable_abstract_state(0).set_value(pose(0))
    port.Eval(sensor_ctx)  # first render builds the VTK pipeline (~1 s): not timed

    t_render, t_detect, t_pnp, t_detect_warm, c_render = [], [], [], [], []
    X_prev = None
    n_ok = 0
    for k in range(1, args.frames + 1):
        src_ctx.get_mutable_abstract_state(0).set_value(pose(k))
        c0 = time.process_time()
        t0 = time.perf_counter()
        image = port.Eval(sensor_ctx).data
        t1 = time.perf_counter()
        c_render.append(time.process_time() - c0)  # CPU of all threads: Mesa's llvmpipe may use several
        pixels, found = detect_markers(image, colors)
        t2 = time.perf_counter()
        X_CO, ok = estimate_pose(pixels, found, POINTS_O, K, X_prev)
        t3 = time.perf_counter()
        t4 = time.perf_counter()
        detect_markers(image, colors)  # again on the same image: shows the cache cost of following a render
        t_detect_warm.append(time.perf_counter() - t4)
        X_prev = X_CO if ok else None
        n_ok += ok
        t_render.append(t1 - t0)
        t_detect.append(t2 - t1)
        t_pnp.append(t3 - t2)

    def stat(name, t):
        t = 1e3 * np.asarray(t)
        print(f"{name:26s} median {np.median(t):6.2f} ms   mean {t.mean():6.2f} ms   p95 {np.percentile(t, 95):6.2f} ms")

    print(f"{args.frames} frames 640x480, PnP ok in {n_ok}")
    stat("render", t_render)
    stat("render CPU (all threads)", c_render)
    stat("detect", t_detect)
    stat("detect (same image again)", t_detect_warm)
    stat("pnp", t_pnp)
    stat("total", np.add(np.add(t_render, t_detect), t_pnp))


if __name__ == "__main__":
    main()
