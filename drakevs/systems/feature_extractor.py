"""feature_extractor: measured pixels → normalised features with the *estimated* intrinsics, and depth estimates."""
from __future__ import annotations

from pydrake.systems.framework import LeafSystem

from drakevs.core.camera import Intrinsics, normalize


class FeatureExtractor(LeafSystem):
    """Ideal-vision extractor: the camera model's pixels are the measurements.

    Outputs `features` (2N, normalised x, y with the controller's intrinsics), `depth_estimates` (N, the true depths
    times `depth_scale`), and passes through the measured `pixels` and `visible` for the blocks downstream.
    """

    def __init__(self, n_points: int, intrinsics_estimate: Intrinsics, depth_scale: float = 1.0):
        super().__init__()
        self._intrinsics = intrinsics_estimate
        self._depth_scale = float(depth_scale)
        n = n_points
        self._pixels = self.DeclareVectorInputPort("pixels", 2 * n)
        self._depths = self.DeclareVectorInputPort("depths", n)
        self._visible = self.DeclareVectorInputPort("visible", n)
        self.DeclareVectorOutputPort("features", 2 * n, self._calc_features, {self._pixels.ticket()})
        self.DeclareVectorOutputPort("depth_estimates", n, self._calc_depths, {self._depths.ticket()})
        self.DeclareVectorOutputPort("pixels", 2 * n, self._calc_pixels, {self._pixels.ticket()})
        self.DeclareVectorOutputPort("visible", n, self._calc_visible, {self._visible.ticket()})

    def _calc_features(self, context, output):
        pixels = self._pixels.Eval(context).reshape(-1, 2)
        output.SetFromVector(normalize(pixels, self._intrinsics).ravel())

    def _calc_depths(self, context, output):
        output.SetFromVector(self._depth_scale * self._depths.Eval(context))

    def _calc_pixels(self, context, output):
        output.SetFromVector(self._pixels.Eval(context))

    def _calc_visible(self, context, output):
        output.SetFromVector(self._visible.Eval(context))
