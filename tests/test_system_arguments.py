"""Bad constructor arguments of the Python API's blocks (probe 3, I1-I3): every LeafSystem of drakevs.systems
refuses them with BadInput (a ValueError), one line naming the argument, instead of reshaping them silently or
failing with a raw error."""
import numpy as np
import pytest

from drakevs.config import Faults
from drakevs.core.camera import Intrinsics
from drakevs.core.weights import WeightParams
from drakevs.errors import BadInput
from drakevs.scenarios.target_motion import TargetMotion
from drakevs.scenarios.tasks import SEED_OBJECT_POINTS

N = len(SEED_OBJECT_POINTS)
POINTS = np.array(SEED_OBJECT_POINTS)
IN_FRONT = np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 2.0], [0, 0, 0, 1]])  # the object 2 m ahead


def _reflection():
    X = np.eye(4)
    X[0, 0] = -1.0  # orthonormal, determinant -1
    return X


def _sheared():
    X = np.eye(4)
    X[0, 1] = 0.1
    return X


def _bottom_row():
    X = np.eye(4)
    X[3] = (1.0, 2.0, 3.0, 4.0)
    return X


def _nan_pose():
    X = np.eye(4)
    X[0, 3] = np.nan
    return X


BAD = {
    "n_points": [-1, 0, 2.5, "3", None, True],
    "points": [np.arange(12.0).reshape(6, 2), np.arange(10.0).reshape(5, 2), np.zeros((0, 3)),
               np.where(np.arange(18).reshape(6, 3) == 4, np.nan, POINTS), np.arange(18.0), "points", None],
    "intrinsics": [None, {"fx": 800.0}, "intrinsics"],
    "pose": [2 * np.eye(4), _bottom_row(), _reflection(), _sheared(), _nan_pose(), np.eye(3), "pose"],
    "period": [0.0, -0.02, float("nan"), float("inf"), "0.02", None],
    "depth_scale": [0.0, -1.0, float("nan"), float("inf"), "1", None],
}
BAD["required_pose"] = BAD["pose"] + [None]  # CameraModel's X_WO may be None (the identity)


def _systems():
    """(system class, good arguments by name, {argument: kind of its bad values in BAD, or a list of them})."""
    from pydrake.geometry import FrameId, SourceId
    from pydrake.multibody.plant import MultibodyPlant

    from drakevs.systems.camera_model import CameraModel
    from drakevs.systems.fault_injector import FaultInjector
    from drakevs.systems.feature_extractor import FeatureExtractor
    from drakevs.systems.hybrid_controller import HybridController
    from drakevs.systems.image_feature_extractor import ImageFeatureExtractor
    from drakevs.systems.joint_velocity_map import JointVelocityMap
    from drakevs.systems.object_motion import ObjectMotion
    from drakevs.systems.pnp_pose_estimator import PnpPoseEstimator
    from drakevs.systems.pose_estimator import GroundTruthPoseEstimator
    from drakevs.systems.rendering import CameraPoseToGeometry
    from drakevs.systems.weight_computer import WeightComputer
    from drakevs.vision.markers import default_colors
    plant = MultibodyPlant(0.0)
    plant.Finalize()
    features = np.zeros((N, 2))
    return [
        (CameraModel, {"points_O": POINTS, "intrinsics": Intrinsics(), "X_WO": np.eye(4)},
         {"points_O": "points", "intrinsics": "intrinsics", "X_WO": "pose"}),
        (FeatureExtractor, {"n_points": N, "intrinsics_estimate": Intrinsics(), "depth_scale": 1.0},
         {"n_points": "n_points", "intrinsics_estimate": "intrinsics", "depth_scale": "depth_scale"}),
        (FaultInjector, {"n_points": N, "intrinsics": Intrinsics(), "faults": Faults(), "period": 0.02},
         {"n_points": "n_points", "intrinsics": "intrinsics", "period": "period",
          "faults": [None, {"pixel_noise_px": 1.0}, Faults(occlusions=((N, 0.0, 1.0),))]}),
        (HybridController, {"method": "ibvs", "features_desired": features, "depths_desired": np.ones(N),
                            "gain": 0.5, "period": 0.02},
         {"method": ["magic", None, 3], "period": "period", "gain": [0.0, -0.5, float("nan"), "0.5", None],
          "features_desired": [np.zeros((4, 3)), np.zeros(12), np.zeros((0, 2)), "features", None],
          "depths_desired": [np.ones(5), np.ones((N, 1)), -np.ones(N), np.full(N, np.nan), "depths", None]}),
        (WeightComputer, {"method": "hybrid", "n_points": N, "intrinsics_estimate": Intrinsics(),
                          "params": WeightParams(), "segment_start": np.zeros(3)},
         {"method": ["magic", None], "n_points": "n_points", "intrinsics_estimate": "intrinsics",
          "params": [None, {"sigma_d": 1.0}], "segment_start": [np.zeros(2), np.full(3, np.nan), "start", None],
          "path_scale": [0.0, -1.0, float("nan")], "reference_point": [-1, N, 1.5]}),
        (PnpPoseEstimator, {"n_points": N, "points_O": POINTS, "intrinsics_estimate": Intrinsics(),
                            "X_CdesO": IN_FRONT, "period": 0.02},
         {"n_points": "n_points", "points_O": "points", "intrinsics_estimate": "intrinsics",
          "X_CdesO": "required_pose",
          "period": "period"}),
        (GroundTruthPoseEstimator, {"n_points": N, "X_WO": np.eye(4), "X_WC_desired": np.eye(4)},
         {"n_points": "n_points", "X_WO": "required_pose", "X_WC_desired": "required_pose"}),
        (ObjectMotion, {"X_WO_initial": np.eye(4), "motion": TargetMotion()},
         {"X_WO_initial": "required_pose", "motion": [None, {"linear_velocity": (0, 0, 0)}]}),
        (ImageFeatureExtractor, {"n_points": N, "colors": default_colors(N), "intrinsics": Intrinsics(),
                                 "intrinsics_estimate": Intrinsics(), "period": 0.02},
         {"n_points": "n_points", "intrinsics": "intrinsics", "intrinsics_estimate": "intrinsics",
          "period": "period", "depth_scale": "depth_scale",
          "colors": [default_colors(N - 1), ("red",) * N, None, 3],
          "faults": [{"seed": 1}, Faults(occlusions=((N, 0.0, 1.0),))]}),
        (JointVelocityMap, {"plant": plant, "camera_frame": plant.world_frame()},
         {"plant": [None, "plant"], "camera_frame": [None, "frame"]}),
        (CameraPoseToGeometry, {"source_id": SourceId.get_new_id(), "frame_id": FrameId.get_new_id()},
         {"source_id": [None, 3], "frame_id": [None, 3]}),
    ]


def _cases():
    cases = []
    for cls, good, bad in _systems():
        for argument, values in bad.items():
            values = BAD[values] if isinstance(values, str) else values
            for k, value in enumerate(values):
                cases.append(pytest.param(cls, good, argument, value, id=f"{cls.__name__}-{argument}-{k}"))
    return cases


CASES = _cases()


@pytest.mark.parametrize("cls, good", [(cls, good) for cls, good, _ in _systems()],
                         ids=[cls.__name__ for cls, _, _ in _systems()])
def test_each_system_is_built_from_its_good_arguments(cls, good):
    cls(**good)


@pytest.mark.parametrize("cls, good, argument, value", CASES)
def test_each_system_refuses_a_bad_argument_naming_it_in_one_line(cls, good, argument, value):
    with pytest.raises(BadInput) as caught:
        cls(**{**good, argument: value})
    message = str(caught.value)
    assert "\n" not in message
    named = {"faults": "faults", "colors": "colors", "method": "method"}.get(argument, argument)
    if argument == "path_scale":
        named = "length_scale"  # WeightComputer hands it to ControlStep as the task's length scale
    assert named in message, message


def test_the_corpus_covers_every_system_of_the_package():
    import inspect

    from pydrake.systems.framework import LeafSystem

    import drakevs.systems as package
    import pkgutil
    import importlib
    covered = {cls for cls, _, _ in _systems()}
    found = set()
    for module in pkgutil.iter_modules(package.__path__):
        mod = importlib.import_module(f"drakevs.systems.{module.name}")
        for _, obj in inspect.getmembers(mod, inspect.isclass):
            if issubclass(obj, LeafSystem) and obj.__module__ == mod.__name__:
                found.add(obj)
    from drakevs.systems.pose_vector import PoseVector
    assert found - covered == {PoseVector}  # PoseVector takes no argument
    assert len(CASES) > 100
