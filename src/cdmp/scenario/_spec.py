"""The schema of a scenario file: pydantic models, strict (``"0.5m"``, ``true`` or ``3.0`` for an
integer are refused, not coerced) and closed (an unknown field is an error), and the bounds on the
sizes of what a file may ask for (:data:`MAX_SAMPLES`, :data:`MAX_SHAPES`, ...), so that what is
accepted is solved in bounded memory and time.

A shape's schema is made from its constructor's signature (:func:`_shape_spec`), so that the two
cannot drift apart.
"""

from __future__ import annotations

import inspect
from typing import Annotated, Literal, Union

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    create_model,
    model_validator,
)

from ..shapes import Box, Capsule, Cone, Cylinder, HalfSpace, Polytope, Sphere
from ..solvers import METHODS

MIN_SAMPLES = 4
MAX_ABS = 1e9
"""Largest accepted magnitude of any number of a scenario or demonstration: beyond it squares overflow."""
MAX_SAMPLES = 100_000
"""Most demonstration samples: 100 s at 1 kHz. The fit's regression matrix (samples x n_basis, at
most 200) then stays below 160 MB; the weights do not get better from more samples."""
MAX_DIMS = 16
"""Most coordinates of a motion (two 7-joint arms and more): the exact method's NLP has
``n_basis x d`` variables and a dense Hessian of their number squared."""
MAX_SHAPES = 256
"""Most shapes in ``avoid`` and in ``stay_inside`` each: ``h`` is one expression over all of them,
evaluated at every constraint point of every solve (200 spheres take about a second, 5000 took 30 s)."""
MAX_FACES = 256
"""Most faces (rows of ``A``) of a polytope, for the same reason (20,000 took 11 s)."""
MAX_VIA_POINTS = 100
"""Most via points: each is a constraint of every NLP and a check of every result (1000 take 2 s,
10,000 took 280 s); a path to follow closely is a demonstration."""
IK_TOLERANCE = 1e-3
"""Default ``demonstration.ik_tolerance`` (m): the largest tool-point error of the IK accepted for a
Cartesian sample or goal; a point farther from every pose inside the joint limits is out of reach."""
N_POINTS_RANGE = (2, 20_000)
"""Accepted ``solver.n_points``: fewer than 2 points is no transcription; more than 20000 is a
typo rather than a request (each method also has its own, smaller limit)."""


class _Spec(BaseModel):
    # strict: "0.5m", true or 3.0 for an integer are mistakes, not values to coerce
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


Number = Annotated[float, Field(ge=-MAX_ABS, le=MAX_ABS)]
Vector = list[Number]


class _ShapeSpec(_Spec):
    velocity: Vector | None = None


SHAPES = {
    "sphere": Sphere,
    "box": Box,
    "capsule": Capsule,
    "cylinder": Cylinder,
    "halfspace": HalfSpace,
    "polytope": Polytope,
    "cone": Cone,
}

_SCALARS = {"radius", "rounding", "offset", "height", "base_radius", "top_radius"}


def _shape_spec(kind, constructor):
    """The schema of a shape: its constructor's arguments and defaults (so the two cannot drift
    apart), each a scalar, a matrix (``A``) or else a vector, plus ``type`` and ``velocity``."""
    fields = {
        name: (
            Number
            if name in _SCALARS
            else Annotated[list[Vector], Field(max_length=MAX_FACES)]
            if name == "A"
            else Vector,
            ... if arg.default is arg.empty else arg.default,
        )
        for name, arg in inspect.signature(constructor).parameters.items()
    }
    return create_model(
        f"{constructor.__name__}Spec", __base__=_ShapeSpec, type=(Literal[kind], ...), **fields
    )


# a Union of a generated tuple of types: there is no `X | Y` spelling of it
ShapeSpec = Annotated[
    Union[tuple(_shape_spec(k, c) for k, c in SHAPES.items())],  # noqa: UP007
    Field(discriminator="type"),
]


class PointsSpec(_Spec):
    t: Annotated[Vector, Field(max_length=MAX_SAMPLES)]
    y: Annotated[list[Vector], Field(max_length=MAX_SAMPLES)]


class DemonstrationSpec(_Spec):
    file: str | None = None
    points: PointsSpec | None = None
    # what the samples are: a robot's joint vectors (its default) or tool-point positions (m, base
    # frame) turned into joint vectors by the IK; without a robot, points of the motion itself
    space: Literal["joint", "cartesian"] | None = None
    ik_tolerance: Annotated[float, Field(gt=0, le=MAX_ABS)] = IK_TOLERANCE

    @model_validator(mode="after")
    def _one_source(self):
        if (self.file is None) == (self.points is None):
            raise ValueError("needs exactly one of 'file' (a CSV) or 'points' ({t: [...], y: [[...]]})")
        return self


GOAL_FORMS = (
    "a joint vector [q1, ..., qn] (without a robot: the point [x, y, ...]) "
    "or a tool point {position: [x, y, z]}"
)
"""What ``goal`` may be, for the error of a goal of another form."""


class PositionSpec(_Spec):
    position: Vector  # a tool point (m, base frame) that the IK turns into a joint vector


def _kind(value):
    """The tag of a list-or-mapping field's value (a mapping's errors are then its fields'); None
    (the error ``goal_form``) for a value that is neither."""
    if isinstance(value, dict):
        return "mapping"
    return "list" if isinstance(value, (list, tuple)) else None


# Fields left out (None) take the core constructors' defaults, which are defined there only.
class DMPSpec(_Spec):
    n_basis: int | None = Field(None, le=200)  # more is a typo, and would take minutes to solve
    alpha_z: Number | None = None
    beta_z: Number | None = None
    alpha_s: Number | None = None


Shapes = Annotated[list[ShapeSpec], Field(max_length=MAX_SHAPES)]


class SafeSetSpec(_Spec):
    avoid: Shapes = []
    stay_inside: Shapes = []
    blend: Number | None = None
    margin: Number | None = None


class ZBFSpec(_Spec):
    gamma: Number | None = None


def _as_list(v):
    """A limit is a number (a norm bound) or a list (per axis); both become a list here."""
    return [v] if isinstance(v, (int, float)) and not isinstance(v, bool) else v


Bound = Annotated[Vector | None, BeforeValidator(_as_list)]


class LimitsSpec(_Spec):
    max_speed: Bound = None
    max_acceleration: Bound = None


class ViaPointSpec(_Spec):
    t: Annotated[float, Field(ge=0, le=MAX_ABS)]
    point: Vector
    tolerance: Annotated[float, Field(gt=0, le=MAX_ABS)]


class SolverSpec(_Spec):
    method: Literal[METHODS] = "exact"
    n_points: int | None = Field(None, ge=N_POINTS_RANGE[0], le=N_POINTS_RANGE[1])
    time_limit: Annotated[float, Field(gt=0, le=MAX_ABS)] | None = None


ROBOT_SOURCES = {"model": (".urdf", ".xml"), "urdf": (".urdf",), "mjcf": (".xml",)}
"""The ``robot:`` fields naming the arm, and the endings of the files each may name."""


class RobotSpec(_Spec):
    model: str | None = None  # kinova_gen3 | panda | a path to a .urdf or MJCF .xml
    urdf: str | None = None  # a path, relative to the scenario file, like model's
    mjcf: str | None = None
    tool: Vector | None = None  # tool point in the flange frame (m)
    flange: str | None = None  # the link carrying the tool (default: the model's flange)
    srdf: str | None = None  # an SRDF whose disable_collisions pairs are no self pairs (a path)
    lower: Vector | None = None  # joint limits narrower than the model file's (rad), one per joint
    upper: Vector | None = None
    fixed_joints: list[str] | None = None  # joints held at their reference position (a gripper's fingers)
    joint_margin: Bound = None  # clearance from the joint limits (rad), one or one per joint
    self_collision: bool = True
    tool_safe_set: SafeSetSpec | None = None  # stay inside / avoid, for the tool point

    @model_validator(mode="after")
    def _one_model(self):
        given = [f for f in ROBOT_SOURCES if getattr(self, f) is not None]
        if len(given) != 1:
            raise ValueError(
                "needs exactly one of 'model' (kinova_gen3, panda or a path), 'urdf' or 'mjcf' (a path), "
                + (f"got {' and '.join(given)}" if given else "got none")
            )
        return self


class ScenarioSpec(_Spec):
    robot: RobotSpec | None = None
    demonstration: DemonstrationSpec
    dmp: DMPSpec = DMPSpec()
    start: Vector | None = None
    goal: (
        Annotated[
            Annotated[Vector, Tag("list")] | Annotated[PositionSpec, Tag("mapping")],
            Discriminator(_kind, custom_error_type="goal_form", custom_error_message="not a goal"),
        ]
        | None
    ) = None
    tau: Annotated[float, Field(gt=0, le=MAX_ABS)] | None = None
    safe_set: SafeSetSpec
    zbf: ZBFSpec = ZBFSpec()
    max_deviation: Number | None = None
    limits: LimitsSpec = LimitsSpec()
    via_points: Annotated[list[ViaPointSpec], Field(max_length=MAX_VIA_POINTS)] = []
    solver: SolverSpec = SolverSpec()
