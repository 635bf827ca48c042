"""image_feature_extractor: a rendered colour image → the ports of the ideal feature_extractor.

Detection runs in a periodic *unrestricted* update at the control period: Drake handles unrestricted updates before
the discrete ones at the same instant, so the controller's update at t_k sees the t_k image, and the image is
rendered and searched once per period however many blocks read the outputs (they read the state). Each marker is
searched first around its blob in the previous image (drakevs.vision.markers.track_markers: the same centres as a
whole-image search, which runs for any marker not found there).
"""
from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from drakevs.config import Faults
from drakevs.core.camera import Intrinsics, normalize
from drakevs.errors import BadInput, shown
from drakevs.systems.ports import check_depth_scale, check_instance, check_intrinsics, check_n_points, check_period
from drakevs.vision.markers import MarkerColor
from drakevs.vision.tracking import measure_image_tracked


class ImageFeatureExtractor(LeafSystem):
    """The feature extractor of rendered vision: coloured markers found in the camera image.

    .. pydrake_system::

        name: feature_extractor
        input_ports:
        - color_image
        - depths
        output_ports:
        - features
        - depth_estimates
        - pixels
        - visible

    Inputs `color_image` (ImageRgba8U) and `depths` (N, m: the depth source: true depths, or the PnP estimate's).

    Outputs, as FeatureExtractor: `features` (2N, normalised with the controller's intrinsics), `depth_estimates`
    (N, depths × depth_scale), `pixels` (2N, measured; NaN where a marker was not found) and `visible` (N, in [0, 1]
    with the border fade; 0 where not found or occluded). Faults (noise, occlusion, NaN) are applied to the
    detections with the fault injector's own model, at the step of the update. Discrete state: the measured pixels
    and visibility, and each marker's blob box (the next image's search region).

    Args: n_points N (an integer, at least 1), colors (N drakevs.vision.markers.MarkerColor, one per point),
    intrinsics (the camera's) and intrinsics_estimate (the controller's), Intrinsics; period (s, positive);
    depth_scale (drakevs.config.ESTIMATION_SCALE_RANGE); faults (drakevs.config.Faults or None). BadInput (a
    ValueError) names the argument that is not of its type or range.
    """

    def __init__(self, n_points: int, colors, intrinsics: Intrinsics, intrinsics_estimate: Intrinsics,
                 period: float, depth_scale: float = 1.0, faults: Faults | None = None):
        n = check_n_points("n_points", n_points)
        try:
            colors = tuple(colors)
        except TypeError:
            raise BadInput(f"colors must be a sequence of MarkerColor, got {shown(colors)}") from None
        if len(colors) != n:
            raise BadInput(f"colors must have n_points = {n} marker colours, got {len(colors)}")
        for k, color in enumerate(colors):
            check_instance(f"colors[{k}]", color, MarkerColor)
        intrinsics = check_intrinsics("intrinsics", intrinsics)
        intrinsics_estimate = check_intrinsics("intrinsics_estimate", intrinsics_estimate)
        period = check_period("period", period)
        depth_scale = check_depth_scale("depth_scale", depth_scale)
        check_instance("faults", faults, Faults, allow_none=True)
        if faults is not None:
            for point, _, _ in faults.occlusions:
                if point >= n:
                    raise BadInput(f"faults.occlusions: occluded point {point} (0-based) does not exist (there are "
                                   f"{n} points)")
        super().__init__()
        self._colors = colors
        self._intrinsics = intrinsics
        self._estimate = intrinsics_estimate
        self._period = period
        self._depth_scale = depth_scale
        self._faults = faults or Faults()
        self._image = self.DeclareAbstractInputPort("color_image", AbstractValue.Make(ImageRgba8U()))
        self._depths = self.DeclareVectorInputPort("depths", n)
        # Before the first update nothing has been seen.
        self._pixels = self.DeclareDiscreteState(np.full(2 * n, np.nan))
        self._visible = self.DeclareDiscreteState(np.zeros(n))
        self._boxes = self.DeclareDiscreteState(np.full(4 * n, -1.0))
        self.DeclareVectorOutputPort("features", 2 * n, self._calc_features, {self.xd_ticket()})
        self.DeclareVectorOutputPort("depth_estimates", n, self._calc_depths, {self._depths.ticket()})
        self.DeclareVectorOutputPort("pixels", 2 * n, self._calc_pixels, {self.xd_ticket()})
        self.DeclareVectorOutputPort("visible", n, self._calc_visible, {self.xd_ticket()})
        # At initialisation too, so a monitor or logger at t = 0 sees the first image, not "nothing visible".
        self.DeclareInitializationUnrestrictedUpdateEvent(self._detect)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._detect)

    def _detect(self, context, state):
        t = context.get_time()
        step = math.floor(t / self._period + 1e-6)  # same step numbering as the fault injector's noise
        previous = context.get_discrete_state(self._boxes).value().reshape(-1, 4).astype(np.int64)
        pixels, visible, boxes = measure_image_tracked(self._image.Eval(context).data, self._colors,
                                                       self._intrinsics, t, step, self._faults, previous)
        state.get_mutable_discrete_state(self._pixels).set_value(pixels.ravel())
        state.get_mutable_discrete_state(self._visible).set_value(visible)
        state.get_mutable_discrete_state(self._boxes).set_value(boxes.ravel().astype(float))
        return EventStatus.Succeeded()

    def _calc_features(self, context, output):
        pixels = context.get_discrete_state(self._pixels).value().reshape(-1, 2)
        output.SetFromVector(normalize(pixels, self._estimate).ravel())

    def _calc_depths(self, context, output):
        output.SetFromVector(self._depth_scale * self._depths.Eval(context))

    def _calc_pixels(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._pixels).value())

    def _calc_visible(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._visible).value())
