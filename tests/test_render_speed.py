"""What makes the rendered loop fast keeps its results: the gl engine's centroids, tracked marker search, one PnP
solve a period."""
import numpy as np
import pytest

import test_vision as tv
from drakevs.config import RunConfig
from drakevs.loop import build_closed_loop
from drakevs.runner import make_simulator
from drakevs.scenarios import seed_task
from drakevs.systems import rendering
from drakevs.vision.markers import default_colors, detect_markers, track_markers

COLORS = default_colors(6)


@pytest.fixture(scope="module")
def scene():
    return tv._Scene()  # the process's engine, as the vision tests


def _moving_views(scene, name, frames=12):
    X0 = tv.pose_from_row(tv.VIEWS[name])
    for k in range(frames):
        X = X0.copy()
        X[0, 3] += 2e-3 * k  # ~1 px a frame sideways
        X[2, 3] += 1e-3 * k
        yield X, scene.render(X).copy()


@pytest.mark.parametrize("name", sorted(tv.VIEWS))
def test_tracked_search_gives_the_whole_image_centres(scene, name):
    boxes = None
    for _, image in _moving_views(scene, name):
        full, found_full = detect_markers(image, COLORS)
        tracked, found, boxes = track_markers(image, COLORS, boxes)
        assert np.array_equal(found, found_full)
        np.testing.assert_allclose(tracked[found], full[found], rtol=0, atol=1e-9)
        assert np.all((boxes[found] >= 0)) and np.all(boxes[~found] == -1)
        # Each box lies in the image and within a marker's size of its centre (a cut marker's centre may lie
        # outside the image, so not always inside its box).
        b, c = boxes[found], tracked[found]
        assert np.all((b[:, :2] >= 0) & (b[:, 2:] < (tv.W, tv.H)) & (b[:, :2] <= b[:, 2:]))
        assert np.all(np.abs((b[:, :2] + b[:, 2:]) / 2 - c) < 15)


def test_tracked_search_with_wrong_or_stale_boxes_falls_back_to_the_whole_image(scene):
    X, image = next(_moving_views(scene, "task2_initial", 1))
    full, found_full = detect_markers(image, COLORS)
    _, _, boxes = track_markers(image, COLORS, None)
    for shift in (40, 300):  # beside the blob, and nowhere near it
        wrong = boxes.copy()
        wrong[:, [0, 2]] += shift
        wrong[:, [0, 2]] = np.minimum(wrong[:, [0, 2]], tv.W - 1)
        tracked, found, _ = track_markers(image, COLORS, wrong)
        assert np.array_equal(found, found_full)
        np.testing.assert_allclose(tracked, full, rtol=0, atol=1e-9)
    # A marker that left: its box finds nothing, and it is reported not found, not stale.
    blank = np.full_like(image, 200)
    tracked, found, new_boxes = track_markers(blank, COLORS, boxes)
    assert not found.any() and np.isnan(tracked).all() and np.all(new_boxes == -1)


def test_tracked_search_skips_the_whole_image_pass_when_every_marker_is_near_its_box(scene, monkeypatch):
    import drakevs.vision.markers as markers
    frames = list(_moving_views(scene, "task2_desired", 3))
    _, _, boxes = track_markers(frames[0][1], COLORS, None)
    calls = []
    resize = markers.cv2.resize
    monkeypatch.setattr(markers.cv2, "resize", lambda *a, **k: calls.append(1) or resize(*a, **k))
    for _, image in frames[1:]:
        _, found, boxes = track_markers(image, COLORS, boxes)
        assert found.all()
    assert calls == []


def test_centroids_on_the_seed_views_with_the_process_renderer():
    # The engine this process renders with ('auto': gl where an X display or Xvfb is at hand, else vtk; one engine
    # a process), with its light (rendering.LIGHT_INTENSITY): centroid rms <= 0.1 px over the four seed views
    # (measured: gl 0.044 px with its level-2 geodesic marker mesh, vtk 0.048 px), and every marker found.
    from pydrake.geometry import SceneGraph
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    rendering.add_marker_object(scene_graph, scene_graph.RegisterSource("o"), tv.X_WO, tv.POINTS_O, COLORS,
                                tv.RADIUS)
    source = builder.AddSystem(tv._PoseSource())
    port, sensor = rendering.add_rendered_camera(builder, scene_graph, tv.INTRINSICS, source.get_output_port(0))
    context = builder.Build().CreateDefaultContext()
    errors = []
    for row in tv.VIEWS.values():
        X_WC = tv.pose_from_row(row)
        source.GetMyContextFromRoot(context).get_mutable_abstract_state(0).set_value(
            rendering.as_rigid_transform(X_WC))
        pixels, found = detect_markers(port.Eval(sensor.GetMyContextFromRoot(context)).data, COLORS)
        truth, _ = tv.project(X_WC, tv.X_WO, tv.POINTS_O)
        assert found.all()
        errors.append(np.linalg.norm(pixels - truth, axis=1))
    e = np.concatenate(errors)
    assert np.sqrt(np.mean(e ** 2)) <= 0.1
    assert e.max() <= 0.5


def test_renderer_choice_is_one_engine_a_process(scene):
    in_use = rendering.resolve_renderer("auto")  # the scene fixture has rendered
    assert in_use == ("gl" if rendering.x_display_available() else "vtk")
    assert rendering.resolve_renderer("vtk") == "vtk"
    other = "vtk" if in_use == "gl" else "gl"
    with pytest.raises(RuntimeError, match="cannot both be used in one process"):
        rendering.make_render_engine(other)
    with pytest.raises(ValueError, match="renderer"):
        RunConfig(renderer="ray-tracer")


def test_one_pnp_solve_per_control_period(monkeypatch):
    import drakevs.systems.pnp_pose_estimator as pnp
    solves = []
    track_pose = pnp.track_pose
    monkeypatch.setattr(pnp, "track_pose", lambda *a: solves.append(1) or track_pose(*a))
    config = RunConfig(method="hybrid", vision="rendered", pose="pnp", duration=0.2)
    loop = build_closed_loop(seed_task("seed2"), config)
    simulator = make_simulator(loop)
    simulator.Initialize()
    solves.clear()
    steps = 10
    for k in range(1, steps + 1):
        simulator.AdvanceTo(k * config.period)
    # One solve at each control instant (its update) and none for the outputs read between instants.
    assert len(solves) == steps


def test_compiled_hsv_equals_opencv_on_every_colour():
    import cv2
    from drakevs.vision import markers
    c = np.arange(1 << 24, dtype=np.uint32)
    rgb = np.stack([(c >> 16) & 255, (c >> 8) & 255, c & 255], -1).astype(np.uint8).reshape(4096, 4096, 3)
    ours = markers.rgb_to_hsv_image(rgb, markers._SDIV, markers._HDIV180)
    assert np.array_equal(ours, cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV))


@pytest.mark.parametrize("name", sorted(tv.VIEWS))
def test_compiled_whole_blob_measurement_equals_the_numpy_one(scene, name, monkeypatch):
    # The kernel measures whole blobs; forcing every marker through the numpy path (masks, connected components,
    # soft centroid, partial fit) gives the same centres and boxes, on views with cut and touching markers.
    from drakevs.vision import markers
    for _, image in _moving_views(scene, name, 4):
        fast = track_markers(image, COLORS, None)
        with monkeypatch.context() as m:
            m.setattr(markers, "_whole_blob", lambda *a: 2)
            slow = track_markers(image, COLORS, None)
        assert np.array_equal(fast[1], slow[1]) and np.array_equal(fast[2], slow[2])
        np.testing.assert_allclose(fast[0][fast[1]], slow[0][slow[1]], rtol=0, atol=1e-9)
