"""The method table of docs/law.md: every method is the one weighted law V_C = −μ (ΛJ)⁺ Λe over a choice of rows and
row weights. A method is data: one `Method` row, read by Python as a dataclass and by the compiled step
(``drakevs.core.step``) as an int64 vector (`Method.record`), field for field in the order of `METHOD_FIELDS`.

Adding a method is adding a row to `METHODS`; a new way of choosing weights or of solving is a new member of
the enum of that field (`PointWeight`, `PoseWeight`, `Solve`) plus its branch in core.step.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from drakevs.core.features import RowLayout
from drakevs.errors import BadInput, shown


class Points(IntEnum):
    """Which image-point rows (x, y) a method uses."""
    NONE = 0
    ALL = 1
    REFERENCE = 2  # the reference point's only (RunConfig.reference_point)


class PointWeight(IntEnum):
    """The weight of the image-point rows (docs/law.md)."""
    ONE = 0
    LAMBDA1 = 1  # λ1 = ω2D / (ω2D + ω3D)
    VISIBILITY = 2  # ω2D
    KC2011 = 3  # Kermorgant's h per coordinate


class PoseWeight(IntEnum):
    """The weight of the translation and θu rows (docs/law.md)."""
    ONE = 0
    LAMBDA2 = 1  # 1 − λ1
    JOINT_MARGIN = 2  # max_j G(q_margin_j; σ_q); 0 without joints (the free camera)


class Solve(IntEnum):
    """How V is obtained from the weighted stack."""
    LEAST_SQUARES = 0  # V = −μ (ΛJ)⁺ Λe
    CONSTRAINED_QP = 1  # V = argmin ‖Λ(J V + μ e)‖² under visibility, twist and joint constraints (docs/qp.md)


# The fields of a method as the compiled step reads them: `Method.record[METHOD_FIELDS.index(name)]`.
METHOD_FIELDS = ("points", "point_weight", "log_depth", "translation", "rotation", "pose_weight", "solve")


@dataclass(frozen=True)
class Method:
    """Which rows a method uses and how each group is weighted (one row of the docs/law.md table).

    log_depth: the log-depth rows of the same points as the point rows (2.5D: the reference point's).
    `record` is the same row as the compiled step reads it (int64, one entry per name of METHOD_FIELDS).
    """

    name: str
    summary: str
    points: Points
    point_weight: PointWeight
    log_depth: bool
    translation: bool
    rotation: bool
    pose_weight: PoseWeight
    solve: Solve = Solve.LEAST_SQUARES
    record: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        record = np.array([int(getattr(self, name)) for name in METHOD_FIELDS], dtype=np.int64)
        record.flags.writeable = False
        object.__setattr__(self, "record", record)

    @property
    def uses_points(self) -> bool:
        return self.points != Points.NONE

    @property
    def constrained(self) -> bool:
        """Whether the twist is a QP's under the constraints of core.constraints (docs/qp.md)."""
        return self.solve == Solve.CONSTRAINED_QP


METHODS: dict[str, Method] = {m.name: m for m in (
    Method("ibvs", "image-based: every image point, weight 1",
           Points.ALL, PointWeight.ONE, False, False, False, PoseWeight.ONE),
    Method("pbvs", "position-based: translation and θu, weight 1",
           Points.NONE, PointWeight.ONE, False, True, True, PoseWeight.ONE),
    Method("2.5d", "Malis 1999: (x, y, log Z) of the reference point and θu",
           Points.REFERENCE, PointWeight.ONE, True, False, True, PoseWeight.ONE),
    Method("kc2011", "Kermorgant & Chaumette 2011: pose rows at 1, each image coordinate weighted by its h",
           Points.ALL, PointWeight.KC2011, False, True, True, PoseWeight.ONE),
    Method("hybrid", "Abdul Hafez: points at λ1, pose at λ2, from visibility and straight-path weights",
           Points.ALL, PointWeight.LAMBDA1, False, True, True, PoseWeight.LAMBDA2),
    Method("hybrid-ibvs", "paper case 1: points at 1, pose rows rising near joint limits",
           Points.ALL, PointWeight.ONE, False, True, True, PoseWeight.JOINT_MARGIN),
    Method("hybrid-pbvs", "paper case 2: pose at 1, points rising near the image border",
           Points.ALL, PointWeight.VISIBILITY, False, True, True, PoseWeight.ONE),
    Method("qp", "PBVS's objective under hard visibility, twist and joint constraints (a QP per instant)",
           Points.NONE, PointWeight.ONE, False, True, True, PoseWeight.ONE, Solve.CONSTRAINED_QP),
    Method("hybrid-qp", "the hybrid's weighted objective under the same constraints (a QP per instant)",
           Points.ALL, PointWeight.LAMBDA1, False, True, True, PoseWeight.LAMBDA2, Solve.CONSTRAINED_QP),
)}

# Every row of the stack (points, log depth of every point, translation, θu; RowLayout's order), weight 1: the
# stack the stability analysis evaluates (drakevs.core.step.stack).
FULL_STACK = Method("full-stack", "every row of the stack", Points.ALL, PointWeight.ONE, True, True, True,
                    PoseWeight.ONE)


def get_method(name: str) -> Method:
    """The method of that name; BadInput (a ValueError) naming the value if there is none."""
    if not isinstance(name, str) or name not in METHODS:
        raise BadInput(f"unknown method {shown(name)}; expected one of {', '.join(METHODS)}")
    return METHODS[name]


def method_rows(method: Method, n_points: int, reference_point: int = 0) -> np.ndarray:
    """Indices into the 3N+6 rows (RowLayout) of the rows `method` uses, in the order the compiled step writes
    them: point rows, log-depth rows, translation, θu."""
    layout = RowLayout(n_points)
    points = {Points.NONE: [], Points.ALL: list(range(n_points)), Points.REFERENCE: [reference_point]}[method.points]
    rows = [r for i in points for r in (2 * i, 2 * i + 1)]
    if method.log_depth:
        rows += [layout.log_depth.start + i for i in points]
    if method.translation:
        rows += list(range(layout.translation.start, layout.translation.stop))
    if method.rotation:
        rows += list(range(layout.rotation.start, layout.rotation.stop))
    return np.array(rows, dtype=np.int64)
