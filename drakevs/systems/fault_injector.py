"""fault_injector: what the vision front end reports, between camera_model and feature_extractor.

Pixels and visibility in, measured pixels and visibility out (visibility in [0, 1]: the border fade and the
occlusions of drakevs.core.faults). `add_faults` / `add_twist_faults` wire it and the actuation faults (latency,
hand-eye error) into a diagram.
"""
from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer
from pydrake.systems.primitives import DiscreteTimeDelay, MatrixGain

from drakevs.config import Faults
from drakevs.core.camera import Intrinsics
from drakevs.core.faults import FADE_BAND_PX, fault_noise, measured_view_into, occlusion_mask, twist_adjoint
from drakevs.core.jit import njit
from drakevs.core.se3 import pose_from_row
from drakevs.errors import BadInput
from drakevs.systems.ports import check_instance, check_intrinsics, check_n_points, check_period


class FaultInjector(LeafSystem):
    """What the vision front end reports: noise, occlusions, the border fade and NaN corruption of drakevs.config.Faults.

    .. pydrake_system::

        name: fault_injector
        input_ports:
        - pixels
        - visible
        output_ports:
        - pixels
        - visible

    Inputs:  pixels (2N, px: the true projection), visible (N: 1 in front and inside the image, else 0).
    Outputs: pixels (2N, px: measured), visible (N, in [0, 1]: the camera's times the 2 px border fade of the
             measured pixel; 0 while occluded).

    Stateless: the noise of control step k = floor(t / period) is drawn from (seed, k), so any evaluation
    order, and any number of evaluations, gives the same measurement.

    Without pixel noise and the NaN fault (`changes_pixels` False) the measured pixels are the input's, bit for
    bit: the pixels output then copies its input, and `add_faults` hands the source's pixels port downstream.

    Args: n_points N (an integer, at least 1), intrinsics (the camera's, Intrinsics), faults (drakevs.config.Faults;
    each occluded point one of the N), period (the control period, s, positive). BadInput (a ValueError) names the
    argument that is not of its type or range."""

    def __init__(self, n_points: int, intrinsics: Intrinsics, faults: Faults, period: float):
        n_points = check_n_points("n_points", n_points)
        intrinsics = check_intrinsics("intrinsics", intrinsics)
        check_instance("faults", faults, Faults)
        period = check_period("period", period)
        for point, _, _ in faults.occlusions:
            if point >= n_points:
                raise BadInput(f"faults.occlusions: occluded point {point} (0-based) does not exist (there are "
                               f"{n_points} points)")
        super().__init__()
        self._intrinsics = intrinsics
        self._faults = faults
        self._period = period
        n = self._n = n_points
        self._size = np.array([intrinsics.width, intrinsics.height, FADE_BAND_PX], dtype=float)
        # What does not change from step to step without the faults that need it: no noise, no occlusion.
        self._no_noise = np.zeros((n, 2))
        self._none_hidden = np.zeros(n, dtype=np.bool_)
        self._pixels = self.DeclareVectorInputPort("pixels", 2 * n)
        self._visible = self.DeclareVectorInputPort("visible", n)
        prerequisites = {self._pixels.ticket(), self._visible.ticket(), self.time_ticket()}
        self.changes_pixels = faults.pixel_noise_px != 0.0 or faults.nan_from_s is not None
        if self.changes_pixels:
            # [measured pixels (2N) | visibility (N)], one measurement (one noise draw) for both outputs
            self._view = self.DeclareCacheEntry(
                "view", ValueProducer(allocate=AbstractValue.Make(np.zeros(3 * n)).Clone, calc=self._calc_view),
                prerequisites)
            self.DeclareVectorOutputPort("pixels", 2 * n, self._calc_pixels, {self._view.ticket()})
            self.DeclareVectorOutputPort("visible", n, self._calc_visible, {self._view.ticket()})
        else:  # the pixels pass through; the visibility is measured at once into the output
            self._measured = np.empty(2 * n)  # scratch of one evaluation: the measured pixels (= the input's)
            self.DeclareVectorOutputPort("pixels", 2 * n, self._copy_pixels, {self._pixels.ticket()})
            self.DeclareVectorOutputPort("visible", n, self._measure_visible, prerequisites)

    def _measure_into(self, context, pixels_out, visible_out):
        t = context.get_time()
        f = self._faults
        noise = self._no_noise
        if f.pixel_noise_px != 0.0:  # the draw of control step k = floor(t / period), t_k = k·period up to rounding
            noise = fault_noise(f.seed, math.floor(t / self._period + 1e-6), 1, self._n, f.pixel_noise_px)[0]
        hidden = occlusion_mask(self._n, f.occlusions, t) if f.occlusions else self._none_hidden
        _measure(self._pixels.Eval(context), self._visible.Eval(context), noise, hidden,
                 f.nan_from_s is not None and t >= f.nan_from_s, self._size, pixels_out, visible_out)

    def _calc_view(self, context, value):
        view = value.get_mutable_value()
        self._measure_into(context, view[:2 * self._n], view[2 * self._n:])

    def _calc_pixels(self, context, output):
        output.SetFromVector(self._view.EvalAbstract(context).get_value()[:2 * self._n])

    def _calc_visible(self, context, output):
        output.SetFromVector(self._view.EvalAbstract(context).get_value()[2 * self._n:])

    def _copy_pixels(self, context, output):
        output.SetFromVector(self._pixels.Eval(context))

    def _measure_visible(self, context, output):
        t = context.get_time()  # _measure_into without pixel noise or the NaN fault
        f = self._faults
        _measure(self._pixels.Eval(context), self._visible.Eval(context), self._no_noise,
                 occlusion_mask(self._n, f.occlusions, t) if f.occlusions else self._none_hidden, False, self._size,
                 self._measured, output.get_mutable_value())


@njit
def _measure(pixels, visibility, noise, hidden, nan_now, size, pixels_out, visible_out):
    """pixels_out (2N) = the measured pixels, visible_out (N) = the visibility (core.faults.measured_view_into);
    size = [W, H, fade band]."""
    n = visibility.shape[0]
    measured_view_into(pixels.reshape((n, 2)), visibility, noise, hidden, nan_now, size[0], size[1], size[2],
                       pixels_out.reshape((n, 2)), visible_out)


def add_faults(builder, pixels_port, visible_port, n_points: int, intrinsics: Intrinsics, faults: Faults,
               period: float):
    """Insert the fault injector after a vision source; returns the (pixels, visible) ports to read instead.

    Always inserted, fault-free too: its border fade is what makes a leaving point's weight fall continuously.
    The pixels port returned is the injector's when a fault changes the pixels (noise, NaN), else `pixels_port`
    itself (the same values, without the copy).
    """
    injector = builder.AddNamedSystem("fault_injector", FaultInjector(n_points, intrinsics, faults, period))
    builder.Connect(pixels_port, injector.GetInputPort("pixels"))
    builder.Connect(visible_port, injector.GetInputPort("visible"))
    return (injector.GetOutputPort("pixels") if injector.changes_pixels else pixels_port,
            injector.GetOutputPort("visible"))


def add_twist_faults(builder, twist_port, faults: Faults, period: float):
    """Latency (k control periods, Drake's DiscreteTimeDelay) and hand-eye error (the twist mapped by the
    mount error's adjoint) on the command path; returns the port the robot should read (twist_port if none)."""
    port = twist_port
    if faults.latency_steps > 0:
        # The twist is itself a discrete state updated at the same instants, so the delay's sampling adds one
        # period by itself: k - 1 buffered steps make the robot apply at t_j the twist computed at t_(j-k).
        delay = builder.AddNamedSystem("latency", DiscreteTimeDelay(period, faults.latency_steps - 1, 6))
        builder.Connect(port, delay.get_input_port())
        port = delay.get_output_port()
    if any(faults.hand_eye):
        mount = builder.AddNamedSystem("hand_eye_error", MatrixGain(twist_adjoint(pose_from_row(faults.hand_eye))))
        builder.Connect(port, mount.get_input_port())
        port = mount.get_output_port()
    return port
