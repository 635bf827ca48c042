"""feature_extractor: measured pixels → normalised features with the *estimated* intrinsics, and depth estimates."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from drakevs.core.camera import Intrinsics
from drakevs.core.jit import njit
from drakevs.systems.ports import check_depth_scale, check_intrinsics, check_n_points


class FeatureExtractor(LeafSystem):
    """Ideal-vision extractor: the camera model's pixels are the measurements.

    .. pydrake_system::

        name: feature_extractor
        input_ports:
        - pixels
        - depths
        - visible
        output_ports:
        - features
        - depth_estimates
        - pixels
        - visible

    Inputs:
      pixels           2N: measured (u, v) of each point (px); NaN where a point is lost.
      depths           N: the depth source (m): true depths, or those of a pose estimate.
      visible          N: each point's visibility in [0, 1] (1 seen, 0 lost, in between: fading at the border).
    Outputs:
      features         2N: normalised (x, y) = ((u − cx)/fx, (v − cy)/fy) with the *controller's* intrinsics.
      depth_estimates  N: depths × depth_scale (m).
      pixels, visible  the inputs passed through (px; [0, 1]), for callers that wire the blocks downstream from
                       the extractor (add_visual_servo reads them from their source).

    Args:
      n_points: N (an integer, at least 1). intrinsics_estimate: the intrinsics the controller believes (Intrinsics).
      depth_scale: the depth estimate's error factor (1: exact), in drakevs.config.ESTIMATION_SCALE_RANGE.
      BadInput (a ValueError) names the argument that is not of its type or range.

    With depth_scale 1 (`scales_depths` False) depth_estimates equals the depths input bit for bit, and
    add_visual_servo wires the depth source itself to the blocks downstream.
    """

    def __init__(self, n_points: int, intrinsics_estimate: Intrinsics, depth_scale: float = 1.0):
        n = check_n_points("n_points", n_points)
        intrinsics_estimate = check_intrinsics("intrinsics_estimate", intrinsics_estimate)
        depth_scale = check_depth_scale("depth_scale", depth_scale)
        super().__init__()
        self._intrinsics = intrinsics_estimate
        self._depth_scale = depth_scale
        self.scales_depths = self._depth_scale != 1.0
        # normalize's (pixels − c) / f on the flat [u1, v1, ...]: the same operations, element for element.
        self._center, self._focal = np.tile(intrinsics_estimate.center, n), np.tile(intrinsics_estimate.focal, n)
        self._pixels = self.DeclareVectorInputPort("pixels", 2 * n)
        self._depths = self.DeclareVectorInputPort("depths", n)
        self._visible = self.DeclareVectorInputPort("visible", n)
        self.DeclareVectorOutputPort("features", 2 * n, self._calc_features, {self._pixels.ticket()})
        self.DeclareVectorOutputPort("depth_estimates", n, self._calc_depths, {self._depths.ticket()})
        self.DeclareVectorOutputPort("pixels", 2 * n, self._calc_pixels, {self._pixels.ticket()})
        self.DeclareVectorOutputPort("visible", n, self._calc_visible, {self._visible.ticket()})

    def _calc_features(self, context, output):
        _normalize_into(self._pixels.Eval(context), self._center, self._focal, output.get_mutable_value())

    def _calc_depths(self, context, output):
        depths = self._depths.Eval(context)
        if self._depth_scale != 1.0:  # 1·Z = Z exactly
            np.multiply(depths, self._depth_scale, out=depths)
        output.SetFromVector(depths)

    def _calc_pixels(self, context, output):
        output.SetFromVector(self._pixels.Eval(context))

    def _calc_visible(self, context, output):
        output.SetFromVector(self._visible.Eval(context))


@njit
def _normalize_into(pixels, center, focal, out):
    """out = (pixels − center) / focal, element for element (normalize's operations on the flat [u1, v1, ...])."""
    for i in range(pixels.shape[0]):
        out[i] = (pixels[i] - center[i]) / focal[i]
