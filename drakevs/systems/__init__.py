"""The LeafSystems of drakevs, one block each; every docstring lists the block's ports.

The vision chain, in order: CameraModel → (FaultInjector) → FeatureExtractor → GroundTruthPoseEstimator (or
PnpPoseEstimator) → WeightComputer → HybridController. `drakevs.add_visual_servo` adds and wires all of them.
"""
from drakevs.systems.camera_model import CameraModel
from drakevs.systems.fault_injector import FaultInjector
from drakevs.systems.feature_extractor import FeatureExtractor
from drakevs.systems.hybrid_controller import HybridController
from drakevs.systems.image_feature_extractor import ImageFeatureExtractor
from drakevs.systems.pnp_pose_estimator import PnpPoseEstimator
from drakevs.systems.pose_estimator import GroundTruthPoseEstimator
from drakevs.systems.pose_vector import PoseVector
from drakevs.systems.weight_computer import WeightComputer

__all__ = ["CameraModel", "FaultInjector", "FeatureExtractor", "GroundTruthPoseEstimator", "HybridController",
           "ImageFeatureExtractor", "PnpPoseEstimator", "PoseVector", "WeightComputer"]
