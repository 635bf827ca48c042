"""Drake building blocks that render the seed object: coloured marker spheres seen by an RgbdSensor.

Two render engines (``drakevs.config.RENDERERS``): ``"vtk"`` (RenderEngineVtk, headless through EGL) and
``"gl"`` (RenderEngineGl: ~12x less CPU a 640x480 frame, measured, but it needs an X display;
``ensure_x_display`` starts a private Xvfb when there is none). ``"auto"`` (every default here) picks the engine
this process already renders with, else gl when a display or Xvfb is at hand, else vtk. One process renders with
one engine: RenderEngineGl's GLX context fails (X error, the process exits) once a RenderEngineVtk has rendered,
so asking for the other engine later raises a RuntimeError instead.

Camera frame C (Drake's RgbdSensor convention and docs/conventions.md): z along the optical axis, x right, y down.
Drake puts pixel centres at u = fx·X/Z + center_x − 0.5, so CameraInfo gets cx + 0.5, cy + 0.5: the
rendered image then follows u = fx·X/Z + cx with pixel (0, 0) centred at u = 0, as detect_markers assumes.
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess

import numpy as np
from pydrake.common import MemoryFile
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    IllustrationProperties,
    InMemoryMesh,
    LightParameter,
    MakeRenderEngineGl,
    MakeRenderEngineVtk,
    Mesh,
    PerceptionProperties,
    RenderCameraCore,
    RenderEngineGlParams,
    RenderEngineVtkParams,
    RenderLabel,
    Rgba,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from drakevs.config import RENDERERS, x_display_available
from drakevs.vision.markers import DRAKE_BACKGROUND_RGB, MarkerColor, default_colors

DEFAULT_RENDERER = "renderer"
DEFAULT_MARKER_RADIUS = 0.018  # m: ~11 px at 1.7 m, so P3 and P5 (28 px apart in seed 1's goal view) do not touch
DEFAULT_NEAR = 0.1  # m; clipping for a working range of 0.3..6 m
DEFAULT_FAR = 10.0
PLATE_RGBA = (0.5, 0.5, 0.5, 1.0)  # neutral grey: zero saturation, never mistaken for a marker


def as_rigid_transform(X) -> RigidTransform:
    """RigidTransform from a RigidTransform or a 4x4 homogeneous matrix."""
    if isinstance(X, RigidTransform):
        return X
    X = np.asarray(X, dtype=float)
    if X.shape != (4, 4):
        raise ValueError(f"expected a RigidTransform or a 4x4 matrix, got shape {X.shape}")
    return RigidTransform(X)


# The point light's intensity per engine, for the same marker shading: VTK's lit core saturates at 2 with a thin
# dark rim; RenderEngineGl at 1 (seed views: centroid rms 0.058 px, jitter 0.001-0.002 px between poses 0.1 mm
# apart, against 0.048 px and 0.017 px for VTK at 2; GL at 2 gave 0.091 px and 0.006 px).
LIGHT_INTENSITY = {"vtk": 2.0, "gl": 1.0}
# The camera's marker mesh per engine (add_marker_object). gl: the level-2 geodesic sphere (320 triangles): a frame
# ~3.4 against ~3.7 ms CPU for the 24 x 16 UV sphere (720 triangles; 1.7 ms with no geometry, 2.6 ms for level 1),
# centroid rms over the four seed views 0.044 px against 0.058 px, seed1 ibvs ending 0.13 mm from the goal against
# 0.51 mm. Level 1 (80 triangles) left every method on seed1 at timeout (0.03-0.08 px). vtk: the UV sphere (its
# cost is per pixel, and its centroids were tuned on it).
MARKER_MESH = {"gl": 2, "vtk": (24, 16)}
_BACKGROUND = Rgba(*(c / 255.0 for c in DRAKE_BACKGROUND_RGB), 1.0)


def _camera_light(intensity: float) -> LightParameter:
    return LightParameter(type="point", frame="camera", position=[0.0, 0.0, 0.0], intensity=float(intensity),
                          attenuation_values=[1.0, 0.0, 0.0])


def render_engine_params(light_intensity: float = LIGHT_INTENSITY["vtk"]) -> RenderEngineVtkParams:
    """VTK parameters for flat, saturated marker colours.

    One point light at the camera centre: its direction to a surface point is the viewing ray, so the
    shading of a sphere is symmetric about the ray through its centre (the default headlight is a
    directional light along the optical axis, which darkens one side of an off-axis sphere and biases
    its centroid). The intensity > 1 drives the lit part of a pure-hue sphere to full value (channels clip
    at 255; zero channels stay zero, so hue and saturation are unchanged) and leaves only a thin,
    symmetric dark rim.
    """
    return RenderEngineVtkParams(lights=[_camera_light(light_intensity)])


_XVFB: list = []  # the private X server of this process, if one was started


def ensure_x_display() -> str:
    """The X display RenderEngineGl will use: $DISPLAY, or a private Xvfb started once (stopped at exit).

    The Xvfb's display number is chosen by Xvfb (-displayfd) and exported as DISPLAY, so processes started
    from this one (sweep workers) share it. The server ends when this process does (the kernel signals it:
    stopping it from an atexit hook would pull the display from under Drake's GL context, still open then).
    RuntimeError if there is no display and no Xvfb.
    """
    if os.environ.get("DISPLAY"):
        return os.environ["DISPLAY"]
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        raise RuntimeError("the gl renderer needs an X display: DISPLAY is not set and Xvfb is not installed "
                           "(apt-get install xvfb), or use the vtk renderer")
    read_end, write_end = os.pipe()
    proc = subprocess.Popen([xvfb, "-displayfd", str(write_end), "-screen", "0", "64x64x24", "-nolisten", "tcp"],
                            pass_fds=(write_end,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True, preexec_fn=_end_with_parent)
    os.close(write_end)
    with os.fdopen(read_end) as pipe:
        number = pipe.readline().strip()
    if not number:
        proc.kill()
        raise RuntimeError("Xvfb did not start (no display number on -displayfd)")
    _XVFB.append(proc)
    os.environ["DISPLAY"] = f":{number}"
    return os.environ["DISPLAY"]


def _end_with_parent() -> None:
    """In the Xvfb child before exec: SIGTERM when the parent process ends (Linux prctl PR_SET_PDEATHSIG)."""
    import ctypes
    import signal
    ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)


_ENGINE_IN_USE: list = []  # the engine kind this process has made, if any


def resolve_renderer(renderer: str) -> str:
    """'vtk' or 'gl' for a RunConfig.renderer value ('auto': the engine this process already uses, else gl when
    an X display or Xvfb is at hand, else vtk)."""
    if renderer not in RENDERERS:
        raise ValueError(f"unknown renderer {renderer!r}; expected one of {', '.join(RENDERERS)}")
    if renderer == "auto":
        if _ENGINE_IN_USE:
            return _ENGINE_IN_USE[0]
        return "gl" if x_display_available() else "vtk"
    return renderer


def _claim(renderer: str) -> None:
    if _ENGINE_IN_USE and _ENGINE_IN_USE[0] != renderer:
        raise RuntimeError(f"this process already renders with the {_ENGINE_IN_USE[0]} engine; RenderEngineVtk and "
                           f"RenderEngineGl cannot both be used in one process (asked for {renderer})")
    if not _ENGINE_IN_USE:
        _ENGINE_IN_USE.append(renderer)


def make_render_engine(renderer: str = "auto"):
    """A RenderEngineVtk ('vtk') or RenderEngineGl ('gl', starting Xvfb if needed) lit by a point light at the
    camera ('auto': see resolve_renderer)."""
    renderer = resolve_renderer(renderer)
    _claim(renderer)
    if renderer == "gl":
        # Mesa's software rasteriser (llvmpipe) in the calling thread unless the user chose: one marker frame is
        # small, and handing it to worker threads cost more than it saved (seed2, 50 Hz: 8.5-8.9 ms CPU a period
        # against 10.0-10.1 with one worker; wall 15-19 ms against 21-26 with Mesa's default, a worker per core,
        # on a shared machine). Mesa reads it when its first context is made. Not measured with vtk: left alone.
        os.environ.setdefault("LP_NUM_THREADS", "0")
        ensure_x_display()
        return MakeRenderEngineGl(RenderEngineGlParams(lights=[_camera_light(LIGHT_INTENSITY["gl"])],
                                                       default_clear_color=_BACKGROUND))
    return MakeRenderEngineVtk(render_engine_params())


def ensure_renderer(scene_graph, name: str = DEFAULT_RENDERER, params: RenderEngineVtkParams | None = None,
                    renderer: str = "auto"):
    """Add a render engine called `name` unless SceneGraph already has one; returns the name.

    `params` (VTK parameters: a RenderEngineVtk) wins over `renderer` ('vtk', 'gl' or 'auto', see
    make_render_engine).
    """
    if not scene_graph.HasRenderer(name):
        if params is not None:
            _claim("vtk")
            engine = MakeRenderEngineVtk(params)
        else:
            engine = make_render_engine(renderer)
        scene_graph.AddRenderer(name, engine)
    return name


def _perception(rgba, label: int) -> PerceptionProperties:
    props = PerceptionProperties()
    props.AddProperty("phong", "diffuse", Rgba(*rgba))
    props.AddProperty("label", "id", RenderLabel(int(label)))
    return props


def _illustration(rgba) -> IllustrationProperties:
    props = IllustrationProperties()
    props.AddProperty("phong", "diffuse", Rgba(*rgba))
    return props


@functools.lru_cache(maxsize=16)
def uv_sphere_obj(radius: float, n_lon: int = 24, n_lat: int = 16) -> str:
    """OBJ text of a UV sphere with smooth normals (n_lon meridians, n_lat bands)."""
    verts = [(0.0, 0.0, 1.0)]
    for i in range(1, n_lat):
        th = np.pi * i / n_lat
        for j in range(n_lon):
            ph = 2.0 * np.pi * j / n_lon
            verts.append((np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)))
    verts.append((0.0, 0.0, -1.0))

    def ring(i, j):  # 1-based OBJ index of vertex j on latitude ring i (1..n_lat-1)
        return 2 + (i - 1) * n_lon + j % n_lon

    last = len(verts)
    faces = [(1, ring(1, j), ring(1, j + 1)) for j in range(n_lon)]
    for i in range(1, n_lat - 1):
        for j in range(n_lon):
            a, b, c, d = ring(i, j), ring(i + 1, j), ring(i + 1, j + 1), ring(i, j + 1)
            faces += [(a, b, c), (a, c, d)]
    faces += [(ring(n_lat - 1, j), last, ring(n_lat - 1, j + 1)) for j in range(n_lon)]
    lines = [f"v {radius * x:.7f} {radius * y:.7f} {radius * z:.7f}" for x, y, z in verts]
    lines += [f"vn {x:.7f} {y:.7f} {z:.7f}" for x, y, z in verts]
    lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in faces]
    return "\n".join(lines) + "\n"


@functools.lru_cache(maxsize=16)
def ico_sphere_obj(radius: float, level: int = 2) -> str:
    """OBJ text of a geodesic sphere with smooth normals: an icosahedron whose faces are split in four `level`
    times, the new vertices pushed onto the sphere (20·4^level triangles, spread evenly over the sphere)."""
    t = (1.0 + 5.0 ** 0.5) / 2.0
    verts = [np.array(v, float) / np.linalg.norm(v) for v in (
        (-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
        (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1))]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
             (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11),
             (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(int(level)):
        middle: dict = {}

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in middle:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                middle[key] = len(verts) - 1
            return middle[key]

        split = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            split += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = split
    lines = [f"v {radius * x:.7f} {radius * y:.7f} {radius * z:.7f}" for x, y, z in verts]
    lines += [f"vn {x:.7f} {y:.7f} {z:.7f}" for x, y, z in verts]
    lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}" for a, b, c in faces]
    return "\n".join(lines) + "\n"


def _perception_sphere(radius, resolution):
    if resolution is None:
        return Sphere(float(radius))
    if isinstance(resolution, int):
        text = ico_sphere_obj(float(radius), resolution)
        return Mesh(InMemoryMesh(mesh_file=MemoryFile(text, ".obj", f"marker_sphere_ico{resolution}.obj")))
    n_lon, n_lat = resolution
    text = uv_sphere_obj(float(radius), int(n_lon), int(n_lat))
    return Mesh(InMemoryMesh(mesh_file=MemoryFile(text, ".obj", f"marker_sphere_{n_lon}x{n_lat}.obj")))


def add_marker_object(
    scene_graph,
    source_id,
    X_WO,
    object_points_O,
    colors=None,
    radius: float = DEFAULT_MARKER_RADIUS,
    *,
    plate: bool = False,
    plate_center_O=(0.0, 0.0, 0.15),
    plate_size=(0.7, 0.7, 0.01),
    name: str = "marker_object",
    first_label: int = 1,
    perception_sphere_resolution="auto",
    renderer: str = "auto",
):
    """Register the object as anchored geometry: one coloured sphere per object point (and optionally a grey plate).

    X_WO: object pose in world (RigidTransform or 4x4). object_points_O: (N, 3) sphere centres in O (m).
    colors: N MarkerColor (default: the first N of MARKER_COLORS). The plate (default: 0.7 x 0.7 x 0.01 m,
    centred 0.15 m along +z_O, i.e. behind every seed point as seen from the seed cameras) is only a neutral
    backdrop, off by default: its ~0.5 m² of lit fragments costs ~5-10 ms per frame in the software
    renderer. Every geometry gets illustration (Meshcat) and/or perception (RgbdSensor) roles; marker i
    has render label first_label + i.
    Rendering speed: Drake's own Sphere is finely tessellated and costs ~2 ms per sphere per frame in the
    software renderer; the camera therefore sees a coarser mesh of the same radius while Meshcat gets the exact
    Sphere: two geometries per marker. perception_sphere_resolution: (n_lon, n_lat) for a UV sphere, an int for
    a geodesic sphere of that level (ico_sphere_obj), None for Drake's Sphere, "auto" for MARKER_MESH of the
    engine `renderer` resolves to (RenderEngineGl's cost grows with the triangles, VTK's with the pixels).
    Returns (list of per-marker (illustration id, perception id), plate GeometryId or None).
    """
    X_WO = as_rigid_transform(X_WO)
    if isinstance(perception_sphere_resolution, str):
        perception_sphere_resolution = MARKER_MESH[resolve_renderer(renderer)]
    pts = np.asarray(object_points_O, dtype=float).reshape(-1, 3)
    if colors is None:
        colors = default_colors(len(pts))
    if len(colors) != len(pts):
        raise ValueError(f"{len(pts)} object points but {len(colors)} colours")
    sphere_ids = []
    for i, (p, c) in enumerate(zip(pts, colors)):
        rgba = c.rgba if isinstance(c, MarkerColor) else tuple(c) + (1.0,) * (4 - len(c))
        X_WP = X_WO @ RigidTransform(p)
        vis = scene_graph.RegisterAnchoredGeometry(
            source_id, GeometryInstance(X_WP, Sphere(float(radius)), f"{name}::marker{i + 1}")
        )
        scene_graph.AssignRole(source_id, vis, _illustration(rgba))
        seen = scene_graph.RegisterAnchoredGeometry(
            source_id,
            GeometryInstance(X_WP, _perception_sphere(radius, perception_sphere_resolution), f"{name}::marker{i + 1}_camera"),
        )
        scene_graph.AssignRole(source_id, seen, _perception(rgba, first_label + i))
        sphere_ids.append((vis, seen))
    plate_id = None
    if plate:
        inst = GeometryInstance(X_WO @ RigidTransform(np.asarray(plate_center_O, float)), Box(*plate_size), f"{name}::plate")
        plate_id = scene_graph.RegisterAnchoredGeometry(source_id, inst)
        scene_graph.AssignRole(source_id, plate_id, _illustration(PLATE_RGBA))
        scene_graph.AssignRole(source_id, plate_id, _perception(PLATE_RGBA, first_label + len(pts)))
    return sphere_ids, plate_id


def make_camera_models(intrinsics, renderer_name: str = DEFAULT_RENDERER, near: float = DEFAULT_NEAR, far: float = DEFAULT_FAR):
    """(ColorRenderCamera, DepthRenderCamera) for intrinsics (fx, fy, cx, cy, width, height),
    pixels as docs/conventions.md defines them."""
    fx, fy, cx, cy, width, height = intrinsics
    info = CameraInfo(int(width), int(height), float(fx), float(fy), float(cx) + 0.5, float(cy) + 0.5)
    core = RenderCameraCore(renderer_name, info, ClippingRange(near, far), RigidTransform())
    return ColorRenderCamera(core, False), DepthRenderCamera(core, DepthRange(near * 1.01, far * 0.99))


class CameraPoseToGeometry(LeafSystem):
    """The camera pose as the pose of one SceneGraph frame (the rendered camera's).

    .. pydrake_system::

        name: camera_pose_to_geometry
        input_ports:
        - X_WC
        output_ports:
        - geometry_pose

    Inputs:  X_WC (AbstractValue[RigidTransform]: the camera in the scene frame W, m).
    Outputs: geometry_pose (AbstractValue[FramePoseVector]: that pose for the frame, to SceneGraph's source port).
    Args: source_id (a SourceId), frame_id (a FrameId); BadInput (a ValueError) names one of another type.
    """

    def __init__(self, source_id, frame_id):
        from pydrake.geometry import FrameId, SourceId
        from drakevs.systems.ports import check_instance
        check_instance("source_id", source_id, SourceId)
        check_instance("frame_id", frame_id, FrameId)
        super().__init__()
        self._frame_id = frame_id
        self._in = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self.DeclareAbstractOutputPort("geometry_pose", lambda: AbstractValue.Make(FramePoseVector()), self._calc)

    def _calc(self, context, output):
        poses = output.get_mutable_value()
        poses.clear()
        poses.set_value(self._frame_id, self._in.Eval(context))


def _add_sensor(builder, scene_graph, parent_frame_id, X_PC, intrinsics, renderer_name, near, far, name):
    color_cam, depth_cam = make_camera_models(intrinsics, renderer_name, near, far)
    sensor = builder.AddSystem(RgbdSensor(parent_frame_id, as_rigid_transform(X_PC), color_cam, depth_cam))
    sensor.set_name(name)
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    return sensor


def add_rendered_camera(
    builder,
    scene_graph,
    intrinsics,
    X_WC_output_port,
    *,
    renderer_name: str = DEFAULT_RENDERER,
    engine_params: RenderEngineVtkParams | None = None,
    near: float = DEFAULT_NEAR,
    far: float = DEFAULT_FAR,
    name: str = "camera",
    renderer: str = "auto",
):
    """A free-flying rendered camera whose pose comes from an upstream port.

    X_WC_output_port: an output port of a system already in `builder` producing an AbstractValue
    RigidTransform, the camera pose in world (camera frame: z optical axis, x right, y down).
    Adds (if missing) the render engine `renderer_name` (`renderer`: 'vtk', 'gl' or 'auto'), a SceneGraph
    source and frame for the camera, a CameraPoseToGeometry writing that frame's pose, and an RgbdSensor on
    the frame. Returns (color_port, sensor): color_port is the sensor's `color_image` output (ImageRgba8U,
    height x width x 4; `.data[..., :3]` is RGB). Rendering happens when that port is evaluated, colour only
    (the sensor's depth and label images are rendered only if someone evaluates their ports).
    """
    ensure_renderer(scene_graph, renderer_name, engine_params, renderer)
    source_id = scene_graph.RegisterSource(f"{name}_pose_source")
    frame_id = scene_graph.RegisterFrame(source_id, GeometryFrame(f"{name}_frame"))
    pose_sys = builder.AddSystem(CameraPoseToGeometry(source_id, frame_id))
    pose_sys.set_name(f"{name}_pose_to_geometry")
    builder.Connect(X_WC_output_port, pose_sys.get_input_port(0))
    builder.Connect(pose_sys.get_output_port(0), scene_graph.get_source_pose_port(source_id))
    sensor = _add_sensor(builder, scene_graph, frame_id, RigidTransform(), intrinsics, renderer_name, near, far, name)
    return sensor.color_image_output_port(), sensor


def add_plant_camera(
    builder,
    scene_graph,
    plant,
    body,
    X_BC,
    intrinsics,
    *,
    renderer_name: str = DEFAULT_RENDERER,
    engine_params: RenderEngineVtkParams | None = None,
    near: float = DEFAULT_NEAR,
    far: float = DEFAULT_FAR,
    name: str = "camera",
    renderer: str = "auto",
):
    """A rendered camera rigidly attached to a MultibodyPlant body (e.g. the iiwa's last link).

    X_BC: camera pose in the body frame (RigidTransform or 4x4). The plant must be registered with
    `scene_graph` (AddMultibodyPlant...), so SceneGraph already receives the body pose.
    Returns (color_port, sensor) as add_rendered_camera. Note the robot's own visual geometry also has the
    perception role and is rendered: keep it out of the view (or near-clip it) with X_BC / `near`.
    """
    ensure_renderer(scene_graph, renderer_name, engine_params, renderer)
    frame_id = plant.GetBodyFrameIdOrThrow(body.index())
    sensor = _add_sensor(builder, scene_graph, frame_id, X_BC, intrinsics, renderer_name, near, far, name)
    return sensor.color_image_output_port(), sensor
