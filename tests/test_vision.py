"""Vision pipeline: Drake rendering -> marker centroids -> PnP, checked against the analytic seed scene."""

import cv2
import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drakevs.systems import rendering as render
from drakevs.vision.markers import MARKER_COLORS, MarkerColor, default_colors, detect_markers, marker_color_from_rgb
from drakevs.vision.pnp import estimate_pose

# --- SPEC §1, written out here so the test does not lean on other modules -------------------------------


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def pose_from_row(row):
    """(Tx, Ty, Tz, R, P, Y): p = (Tx, Ty, Tz), R = Rz(R)·Ry(P)·Rx(Y)."""
    X = np.eye(4)
    X[:3, 3] = row[:3]
    X[:3, :3] = _rz(row[3]) @ _ry(row[4]) @ _rx(row[5])
    return X


FX = FY = 1000.0
CX, CY = 320.0, 240.0
W, H = 640, 480
INTRINSICS = (FX, FY, CX, CY, W, H)
K = np.array([[FX, 0, CX], [0, FY, CY], [0, 0, 1.0]])
POINTS_O = np.array(
    [[0, 0, 0], [0.25, 0.25, 0], [-0.25, 0.25, 0], [-0.25, -0.25, 0], [-0.25, 0.25, -0.2], [-0.2, -0.2, 0.1]]
)
X_WO = pose_from_row((0, 0, 0, 0, 0, -1.57))
VIEWS = {
    "task1_initial": (0, -1.7, 0, 0, 0, -1.57),
    "task1_desired": (0, -1.7, 0, 0, 0.78, -1.57),
    "task2_initial": (2.15, -2.09, 0, 0.8, -0.6, -1.57),
    "task2_desired": (0, -1.5, 0, 0, 0, -1.57),
}
RADIUS = render.DEFAULT_MARKER_RADIUS  # the marker size the closed loop renders


def project(X_WC, X_WO, points_O):
    """u = fx·X/Z + cx, v = fy·Y/Z + cy of the points in camera frame C; also returns the depths."""
    X_CO = np.linalg.inv(X_WC) @ X_WO
    pc = points_O @ X_CO[:3, :3].T + X_CO[:3, 3]
    uv = np.column_stack((FX * pc[:, 0] / pc[:, 2] + CX, FY * pc[:, 1] / pc[:, 2] + CY))
    return uv, pc[:, 2]


def rotation_error(R_a, R_b):
    c = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


# --- a rendered seed scene -----------------------------------------------------------------------------


class _PoseSource(LeafSystem):
    """X_WC held in abstract state, so a test can move the camera between renders."""

    def __init__(self):
        super().__init__()
        index = self.DeclareAbstractState(AbstractValue.Make(RigidTransform()))
        self.DeclareStateOutputPort("X_WC", index)


class _Scene:
    def __init__(self):
        builder = DiagramBuilder()
        scene_graph = builder.AddSystem(SceneGraph())
        source_id = scene_graph.RegisterSource("seed_object")
        render.add_marker_object(scene_graph, source_id, X_WO, POINTS_O, default_colors(6), RADIUS)
        self.pose_source = builder.AddSystem(_PoseSource())
        self.color_port, self.sensor = render.add_rendered_camera(
            builder, scene_graph, INTRINSICS, self.pose_source.get_output_port(0)
        )
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self._pose_ctx = self.pose_source.GetMyContextFromRoot(self.context)
        self._sensor_ctx = self.sensor.GetMyContextFromRoot(self.context)

    def render(self, X_WC):
        self._pose_ctx.get_mutable_abstract_state(0).set_value(RigidTransform(X_WC))
        return self.color_port.Eval(self._sensor_ctx).data


@pytest.fixture(scope="module")
def scene():
    return _Scene()


@pytest.fixture(scope="module")
def seed_detections(scene):
    out = {}
    for name, row in VIEWS.items():
        X_WC = pose_from_row(row)
        image = scene.render(X_WC)
        pixels, found = detect_markers(image, default_colors(6))
        truth, _ = project(X_WC, X_WO, POINTS_O)
        out[name] = (X_WC, image, pixels, found, truth)
    return out


# --- (1) centroid accuracy -----------------------------------------------------------------------------


def test_rendered_image_shape_background_and_marker_colours(scene):
    X_WC = pose_from_row(VIEWS["task1_initial"])
    image = scene.render(X_WC)
    assert image.shape == (H, W, 4) and image.dtype == np.uint8
    hsv = cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2HSV)
    # A corner sees only the background: low saturation, so never a marker.
    assert hsv[:5, :5, 1].max() < 100
    # The light makes each sphere's core the full, saturated colour (a 5x5 patch at its projected centre;
    # P3 is skipped: P5 covers part of it in this view).
    truth, _ = project(X_WC, X_WO, POINTS_O)
    for i, (u, v) in enumerate(np.round(truth).astype(int)):
        if i == 2:
            continue
        patch = image[v - 2 : v + 3, u - 2 : u + 3, :3].reshape(-1, 3).astype(int)
        expected = np.array(default_colors(6)[i].rgb) * 255
        assert np.abs(patch - expected).max() <= 40, (i, patch.min(axis=0), patch.max(axis=0))


def test_centroids_match_analytic_projection(seed_detections):
    errors = []
    for name, (_, _, pixels, found, truth) in seed_detections.items():
        assert found.all(), f"{name}: markers not found: {np.flatnonzero(~found) + 1}"
        e = np.linalg.norm(pixels - truth, axis=1)
        errors.append(e)
        print(f"{name}: rms {np.sqrt(np.mean(e**2)):.3f} px, max {e.max():.3f} px, per point {np.round(e, 3)}")
    e = np.concatenate(errors)
    rms, worst = float(np.sqrt(np.mean(e**2))), float(e.max())
    print(f"all seed views: rms {rms:.3f} px, max {worst:.3f} px")
    assert rms <= 0.3
    assert worst <= 0.75


def test_border_cut_and_touching_markers_are_fitted(seed_detections):
    # Task 1 desired: P5 is cut by the bottom border; task 1 initial: P5 partly hides P3. The plain area
    # centroid is off by ~5.5 px and ~0.9 px there; the free-outline circle fit must do much better.
    _, image, pixels, found, truth = seed_detections["task1_desired"]
    plain, plain_found = detect_markers(image, default_colors(6), fit_partial=False)
    assert plain_found[4] and np.linalg.norm(plain[4] - truth[4]) > 2.0  # the bias the fit removes
    assert np.linalg.norm(pixels[4] - truth[4]) < 0.75
    _, image, pixels, found, truth = seed_detections["task1_initial"]
    plain, _ = detect_markers(image, default_colors(6), fit_partial=False)
    assert np.linalg.norm(plain[2] - truth[2]) > 0.5
    assert np.linalg.norm(pixels[2] - truth[2]) < 0.4


def test_camera_on_plant_body_matches_free_camera(seed_detections):
    # Variant (c): the sensor rides a MultibodyPlant body (here a free body placed at X_WB) with a fixed
    # X_BC; it must see exactly what the free-flying camera sees at X_WC = X_WB·X_BC.
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    body = plant.AddRigidBody("camera_mount", SpatialInertia.SolidSphereWithMass(0.1, 0.05))
    plant.Finalize()
    # With the grey backdrop plate this time: it must not disturb the detection.
    render.add_marker_object(
        scene_graph, scene_graph.RegisterSource("seed_object"), X_WO, POINTS_O, default_colors(6), RADIUS, plate=True
    )
    X_BC = np.eye(4)
    X_BC[:3, :3] = _rz(0.4)
    X_BC[:3, 3] = (0.05, -0.1, 0.08)
    color_port, sensor = render.add_plant_camera(builder, scene_graph, plant, body, X_BC, INTRINSICS)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    X_WC, _, pixels_free, found_free, truth = seed_detections["task2_initial"]
    plant.SetFreeBodyPose(plant.GetMyMutableContextFromRoot(ctx), body, RigidTransform(X_WC @ np.linalg.inv(X_BC)))
    image = color_port.Eval(sensor.GetMyContextFromRoot(ctx)).data
    pixels, found = detect_markers(image, default_colors(6))
    assert found.all() and found_free.all()
    # Not bit-identical: VTK anti-aliases the sphere outlines against the grey plate instead of the sky.
    assert np.abs(pixels - pixels_free).max() < 0.25
    assert np.linalg.norm(pixels - truth, axis=1).max() < 0.5


# --- (2) not found -------------------------------------------------------------------------------------


def test_marker_out_of_view_is_not_found(scene):
    X_WC = pose_from_row(VIEWS["task1_initial"])
    shift = np.eye(4)
    shift[0, 3] = -0.45  # camera moves left along its x: the image content moves right by ~265 px
    X_WC = X_WC @ shift
    truth, depth = project(X_WC, X_WO, POINTS_O)
    r_px = FX * RADIUS / depth
    outside = (truth[:, 0] - r_px > W - 0.5) | (truth[:, 0] + r_px < -0.5)
    inside = (truth[:, 0] - r_px > 2) & (truth[:, 0] + r_px < W - 3) & (truth[:, 1] - r_px > 2) & (truth[:, 1] + r_px < H - 3)
    assert outside.any() and inside.any()
    pixels, found = detect_markers(scene.render(X_WC), default_colors(6))
    assert not found[outside].any()
    assert np.isnan(pixels[outside]).all()
    assert found[inside].all()
    assert np.linalg.norm(pixels[inside] - truth[inside], axis=1).max() < 0.75


def test_occluded_marker_is_not_found(scene):
    # Camera on the line through P5 and P3 (same x, y in O), looking along z_O: P5 (nearer, same radius)
    # hides P3 completely.
    X_OC = np.eye(4)
    X_OC[:3, 3] = (-0.25, 0.25, -2.6)  # far enough for the other points to stay in view
    X_WC = X_WO @ X_OC
    pixels, found = detect_markers(scene.render(X_WC), default_colors(6))
    assert not found[2] and np.isnan(pixels[2]).all()
    truth, _ = project(X_WC, X_WO, POINTS_O)
    assert np.all((truth > 30) & (truth < (W - 30, H - 30)))
    assert found[[0, 1, 3, 4, 5]].all()
    # P5 itself is seen whole (P3 lies entirely behind it).
    assert np.linalg.norm(pixels[4] - truth[4]) < 0.5


def test_detection_is_stateless_and_blank_image_finds_nothing(seed_detections):
    _, image, _, _, _ = seed_detections["task2_initial"]
    detect_markers(image, default_colors(6))
    blank = np.full((H, W, 3), 200, np.uint8)
    pixels, found = detect_markers(blank, default_colors(6))
    assert not found.any() and np.isnan(pixels).all()


def test_synthetic_discs_hue_wrap_and_extension():
    # Drawn discs, no Drake: exact centres known; a red of hue 178 (wraps past 180) still counts as red;
    # an extra colour built with marker_color_from_rgb is found.
    orange = marker_color_from_rgb("orange", (1.0, 0.5, 0.0))
    colors = [MARKER_COLORS[0], MARKER_COLORS[2], orange]
    img = np.full((H, W, 3), 128, np.uint8)
    centres = np.array([[100.0, 120.0], [400.0, 300.0], [250.0, 60.0]])
    rgb = [(255, 0, 10), (0, 0, 255), (255, 128, 0)]
    shift = 4  # sub-pixel centres through cv2.circle's fixed-point coordinates
    for (u, v), c in zip(centres, rgb):
        cv2.circle(img, (int(u * 16), int(v * 16)), 14 * 16, c, -1, lineType=cv2.LINE_8, shift=shift)
    pixels, found = detect_markers(img, colors)
    assert found.all()
    assert np.abs(pixels - centres).max() < 0.1
    assert isinstance(orange, MarkerColor) and abs(orange.hue - 15) <= 1


# --- (3) PnP -------------------------------------------------------------------------------------------


def test_pnp_from_rendered_seed_views(seed_detections):
    for name, (X_WC, _, pixels, found, _) in seed_detections.items():
        X_CO_true = np.linalg.inv(X_WC) @ X_WO
        for previous in (None, X_CO_true):
            X_CO, ok = estimate_pose(pixels, found, POINTS_O, K, previous)
            assert ok, name
            dt_mm = 1e3 * np.linalg.norm(X_CO[:3, 3] - X_CO_true[:3, 3])
            dr_mrad = 1e3 * rotation_error(X_CO[:3, :3], X_CO_true[:3, :3])
            print(f"{name} ({'guess' if previous is not None else 'no guess'}): {dt_mm:.2f} mm, {dr_mrad:.2f} mrad")
            assert dt_mm < 2.5 and dr_mrad < 5.0, name  # measured <= 0.8 mm, 2.6 mrad


def test_pnp_exact_pixels_recovers_pose():
    rng = np.random.default_rng(0)
    for name, row in VIEWS.items():
        X_WC = pose_from_row(row)
        X_CO_true = np.linalg.inv(X_WC) @ X_WO
        truth, _ = project(X_WC, X_WO, POINTS_O)
        found = np.ones(len(POINTS_O), bool)
        perturbed = X_CO_true.copy()
        perturbed[:3, 3] += rng.normal(scale=0.02, size=3)
        perturbed[:3, :3] = _rz(0.03) @ _rx(-0.02) @ perturbed[:3, :3]
        for previous in (None, perturbed):
            X_CO, ok = estimate_pose(truth, found, POINTS_O, K, previous)
            assert ok, name
            assert np.linalg.norm(X_CO[:3, 3] - X_CO_true[:3, 3]) < 1e-6, name
            assert rotation_error(X_CO[:3, :3], X_CO_true[:3, :3]) < 1e-6, name
        # Any 4 of the points (P1..P4 are coplanar) suffice.
        some = np.array([True, True, True, True, False, False])
        X_CO, ok = estimate_pose(truth, some, POINTS_O, K)
        assert ok and np.linalg.norm(X_CO[:3, 3] - X_CO_true[:3, 3]) < 1e-6, name


# --- (4) PnP rejections --------------------------------------------------------------------------------


def test_pnp_needs_four_points():
    X_WC = pose_from_row(VIEWS["task1_initial"])
    truth, _ = project(X_WC, X_WO, POINTS_O)
    X_CO_true = np.linalg.inv(X_WC) @ X_WO
    found = np.array([True, True, True, False, False, False])
    for previous in (None, X_CO_true):
        X_CO, ok = estimate_pose(truth, found, POINTS_O, K, previous)
        assert not ok and np.isnan(X_CO).all()
    # A "found" point with a NaN pixel does not count.
    pixels = truth.copy()
    pixels[3] = np.nan
    X_CO, ok = estimate_pose(pixels, np.array([True] * 4 + [False] * 2), POINTS_O, K)
    assert not ok and np.isnan(X_CO).all()


def test_pnp_rejects_inconsistent_pixels():
    # Pixels that no pose explains (object points permuted against their pixels): the reprojection check fails.
    X_WC = pose_from_row(VIEWS["task2_desired"])
    truth, _ = project(X_WC, X_WO, POINTS_O)
    scrambled = truth[[3, 5, 0, 4, 1, 2]]
    X_CO, ok = estimate_pose(scrambled, np.ones(6, bool), POINTS_O, K)
    assert not ok and np.isnan(X_CO).all()
