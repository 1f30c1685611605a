"""Machine descriptions: the immutable model of a CFS or SDT.

A machine is loaded once and never changes (pinocchio's `Model`); everything that varies per tick is
passed to the free functions of `core.kinematics`, `core.planner` and `core.drives`.

Files are JSON in the format of DESIGN.md ("Machine JSON"): lengths in metres, angles in degrees,
rates per second. The two presets live in `core/machines/` and carry the reasoning for every limit
beside the number (the `why` fields). Joint numbering follows the paper: CFS q1 arm, q2 roll,
q3 pitch; SDT q1 arm, q2 yaw (relative to the arm), q3 roll, q4 pitch.
"""

from __future__ import annotations

import json
import math
from collections.abc import Collection
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from core.errors import InvalidInput, Issue

MachineKind = Literal["cfs", "sdt"]
AxisName = Literal["arm", "yaw", "roll", "pitch"]
BodyPointName = Literal["head", "heart", "feet"]

# The joint layout each kind must have; the closed-form kinematics assume exactly these chains.
AXIS_NAMES: dict[MachineKind, tuple[AxisName, ...]] = {
    "cfs": ("arm", "roll", "pitch"),
    "sdt": ("arm", "yaw", "roll", "pitch"),
}

PRESETS: tuple[MachineKind, ...] = ("cfs", "sdt")


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class DHRow(_Frozen):
    """One standard Denavit-Hartenberg link: A = Rz(q + theta_offset) Tz(d) Tx(a) Rx(alpha)."""

    theta_offset_deg: float
    d_m: float
    a_m: float
    alpha_deg: float


class DriveGains(_Frozen):
    """Cascade of the simulated servo drive of one axis (see core.drives).

    The velocity loop outputs an acceleration command (torque over inertia), so the gains do not
    depend on the axis inertia. Bandwidths step up by 5-10x from loop to loop, as in a real drive.
    """

    position_gain_1_s: float = Field(gt=0, description="P gain of the position loop, 1/s")
    velocity_gain_1_s: float = Field(gt=0, description="P gain of the velocity loop, 1/s")
    velocity_integral_1_s: float = Field(
        ge=0, description="integral corner of the velocity PI (Ki = Kv * this), 1/s"
    )
    current_lag_s: float = Field(gt=0, description="time constant of the torque/current loop, s")
    acc_headroom: float = Field(
        ge=1, description="drive acceleration saturation as a multiple of the axis limit"
    )
    overspeed_factor: float = Field(gt=1, description="overspeed fault above this x max velocity")
    following_error_window_deg: float = Field(gt=0)
    following_error_timeout_s: float = Field(gt=0)
    setpoint_timeout_s: float = Field(gt=0, description="fault when set-points stop this long")
    quick_stop_decel_deg_s2: float = Field(
        gt=0, description="deceleration of the E-stop reaction (CiA 402 quick stop), deg/s^2"
    )


class Axis(_Frozen):
    """Limits of one joint. Continuous axes (slip rings) have min_deg = max_deg = None."""

    name: AxisName
    min_deg: float | None
    max_deg: float | None
    max_vel_deg_s: float = Field(gt=0)
    max_acc_deg_s2: float = Field(gt=0)
    max_jerk_deg_s3: float = Field(gt=0)
    drive: DriveGains
    why: str = ""

    @model_validator(mode="after")
    def _range(self) -> Axis:
        if (self.min_deg is None) != (self.max_deg is None):
            raise ValueError(
                "min_deg and max_deg must both be numbers or both be null (continuous)"
            )
        if self.min_deg is not None and self.max_deg is not None and self.min_deg >= self.max_deg:
            raise ValueError(f"min_deg {self.min_deg} must be below max_deg {self.max_deg}")
        return self

    @property
    def continuous(self) -> bool:
        return self.min_deg is None

    @cached_property
    def limits_rad(self) -> AxisLimits:
        """The same limits in radians, for the engine."""
        r = math.radians
        return AxisLimits(
            min=-math.inf if self.min_deg is None else r(self.min_deg),
            max=math.inf if self.max_deg is None else r(self.max_deg),
            vel=r(self.max_vel_deg_s),
            acc=r(self.max_acc_deg_s2),
            jerk=r(self.max_jerk_deg_s3),
        )


class AxisLimits(_Frozen):
    """Axis limits in rad, rad/s, rad/s^2, rad/s^3 (continuous axes: min=-inf, max=+inf)."""

    min: float
    max: float
    vel: float
    acc: float
    jerk: float


class Machine(_Frozen):
    """A centrifuge: DH chain, axis limits, G limits and timing. Immutable once loaded."""

    name: str
    kind: MachineKind
    description: str = ""
    dh: tuple[DHRow, ...]
    axes: tuple[Axis, ...]
    max_g: float = Field(gt=1, description="largest G the machine may give a person")
    max_onset_g_s: float = Field(gt=0, description="largest onset rate a profile may ask for")
    min_baseline_g: float = Field(gt=1, description="lowest G a profile may ask for")
    abort_offset_rate_g_s: float = Field(gt=0, description="G/s back to baseline on abort")
    default_offset_rate_g_s: float = Field(
        gt=0, description="G/s of the return ramp added when a profile does not end at baseline"
    )
    max_corner_deviation_g: float = Field(
        gt=0, description="largest |G - G_cmd| the planner may spend rounding one corner"
    )
    interpolation_period_s: float = Field(gt=0)
    servo_period_s: float = Field(gt=0)
    body_points_m: dict[BodyPointName, tuple[float, float, float]] = Field(
        description="offsets of head, heart and feet from the reference point, pilot frame, m"
    )
    why: dict[str, str] = Field(default_factory=dict)

    @field_validator("body_points_m")
    @classmethod
    def _all_points(
        cls, v: dict[BodyPointName, tuple[float, float, float]]
    ) -> dict[BodyPointName, tuple[float, float, float]]:
        missing = {"head", "heart", "feet"} - set(v)
        if missing:
            raise ValueError(f"missing body points {sorted(missing)}")
        return v

    @model_validator(mode="after")
    def _chain_matches_kind(self) -> Machine:
        names = AXIS_NAMES[self.kind]
        if tuple(a.name for a in self.axes) != names:
            raise ValueError(
                f"axes: a {self.kind} machine has the axes {list(names)} in that order, "
                f"got {[a.name for a in self.axes]}"
            )
        if len(self.dh) != len(names):
            raise ValueError(
                f"dh: a {self.kind} machine has {len(names)} DH rows, got {len(self.dh)}"
            )
        for i, (row, want) in enumerate(zip(self.dh, _dh_shape(self.kind), strict=True)):
            for field, wanted in want.items():
                got = getattr(row, field)
                if wanted == "positive":
                    if not got > 0:
                        raise ValueError(f"dh[{i}].{field}: {got} must be > 0")
                elif not math.isclose(got, wanted, abs_tol=1e-12):
                    raise ValueError(
                        f"dh[{i}].{field}: {got}, but a {self.kind} chain needs {wanted} "
                        "(the closed-form kinematics assume the paper's chain)"
                    )
        if not self.servo_period_s < self.interpolation_period_s:
            raise ValueError("servo_period_s must be shorter than interpolation_period_s")
        ratio = self.interpolation_period_s / self.servo_period_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"interpolation_period_s / servo_period_s = {ratio:g} must be a whole number"
            )
        if self.min_baseline_g >= self.max_g:
            raise ValueError(
                f"min_baseline_g {self.min_baseline_g} must be below max_g {self.max_g}"
            )
        if self.max_onset_g_s > 0 and self.abort_offset_rate_g_s > self.max_onset_g_s:
            raise ValueError(
                f"abort_offset_rate_g_s {self.abort_offset_rate_g_s} exceeds max_onset_g_s "
                f"{self.max_onset_g_s}"
            )
        return self

    # Geometry and joint layout, read by the kinematics.
    @property
    def a1(self) -> float:
        """Arm length: horizontal distance of the pilot reference point from the main axis, m."""
        return self.dh[0].a_m

    @property
    def d2(self) -> float:
        """Height of the reference point above the arm plane (SDT yaw frame), m; 0 on the CFS."""
        return self.dh[1].d_m if self.kind == "sdt" else 0.0

    @property
    def n_axes(self) -> int:
        return len(self.axes)

    @property
    def axis_names(self) -> tuple[AxisName, ...]:
        return AXIS_NAMES[self.kind]

    def index(self, axis: AxisName) -> int:
        """Joint index (0-based) of a named axis; ValueError if the machine has no such axis."""
        return self.axis_names.index(axis)

    @property
    def has_yaw(self) -> bool:
        return self.kind == "sdt"

    @property
    def servo_steps_per_tick(self) -> int:
        return round(self.interpolation_period_s / self.servo_period_s)

    def park(self) -> tuple[float, ...]:
        """Joint angles at rest, rad: every axis at zero, pilot upright, facing along the arm."""
        return (0.0,) * self.n_axes

    def to_contract(self) -> dict:
        """The machine as the JSON of DESIGN.md (what `centrifuge machine --json` prints)."""
        return self.model_dump(mode="json")

    def __str__(self) -> str:
        lines = [f"{self.name} ({self.kind.upper()}, {self.n_axes} axes)"]
        if self.description:
            lines.append(self.description)
        lines.append("")
        lines.append(" link | joint | theta        |   d [m] |   a [m] | alpha [deg]")
        for i, (row, axis) in enumerate(zip(self.dh, self.axes, strict=True), start=1):
            theta = f"q{i}" + (f" {row.theta_offset_deg:+g}" if row.theta_offset_deg else "")
            lines.append(
                f" {i:4d} | {axis.name:5s} | {theta:12s} | {row.d_m:7.3f} | {row.a_m:7.3f} |"
                f" {row.alpha_deg:+7.1f}"
            )
        lines.append("")
        lines.append(" axis  |        range [deg] | vel [deg/s] | acc [deg/s^2] | jerk [deg/s^3]")
        for axis in self.axes:
            rng = "continuous" if axis.continuous else f"{axis.min_deg:+.0f} .. {axis.max_deg:+.0f}"
            lines.append(
                f" {axis.name:5s} | {rng:>18s} | {axis.max_vel_deg_s:11.1f} |"
                f" {axis.max_acc_deg_s2:13.1f} | {axis.max_jerk_deg_s3:14.1f}"
            )
        lines.append("")
        lines.append(
            f" max G {self.max_g:g}, max onset {self.max_onset_g_s:g} G/s, lowest baseline "
            f"{self.min_baseline_g:g} G, abort offset {self.abort_offset_rate_g_s:g} G/s, "
            f"corner rounding <= {self.max_corner_deviation_g:g} G"
        )
        lines.append(
            f" interpolation {self.interpolation_period_s * 1e3:g} ms, servo "
            f"{self.servo_period_s * 1e3:g} ms"
        )
        for name, (x, y, z) in self.body_points_m.items():
            lines.append(f" {name:5s} at ({x:+.2f}, {y:+.2f}, {z:+.2f}) m from the reference point")
        return "\n".join(lines)


def _dh_shape(kind: MachineKind) -> list[dict[str, float | str]]:
    """The DH rows of PHYSICS.md (paper's Table 1; Table 2 with its q2/q3 typos corrected)."""
    if kind == "cfs":
        return [
            {"theta_offset_deg": 0.0, "d_m": 0.0, "a_m": "positive", "alpha_deg": 90.0},
            {"theta_offset_deg": 90.0, "d_m": 0.0, "a_m": 0.0, "alpha_deg": 90.0},
            {"theta_offset_deg": 90.0, "d_m": 0.0, "a_m": 0.0, "alpha_deg": -90.0},
        ]
    return [
        {"theta_offset_deg": 0.0, "d_m": 0.0, "a_m": "positive", "alpha_deg": 0.0},
        {"theta_offset_deg": 0.0, "d_m": "positive", "a_m": 0.0, "alpha_deg": 90.0},
        {"theta_offset_deg": 90.0, "d_m": 0.0, "a_m": 0.0, "alpha_deg": 90.0},
        {"theta_offset_deg": 90.0, "d_m": 0.0, "a_m": 0.0, "alpha_deg": -90.0},
    ]


def machine_from_dict(data: object, *, source: str = "machine") -> Machine:
    """Validate a machine description; InvalidInput lists every bad field with its value."""
    try:
        return Machine.model_validate(data)
    except ValidationError as exc:
        raise InvalidInput(source, issues_from_validation(exc)) from None


def issues_from_validation(
    exc: ValidationError, *, union_tags: Collection[str] = ()
) -> list[Issue]:
    """Turn pydantic's errors into located issues (field path, value, rule).

    `union_tags` are the tags of the model's discriminated unions: pydantic puts the tag into the
    location (`segments.3.ramp.rate_g_s`) where a person expects `segments[3].rate_g_s`. A validator
    that raises `InvalidInput` contributes its own issues, located under the validator's field.
    """
    out = []
    for err in exc.errors(include_url=False):
        loc = err["loc"]
        parts = [
            p
            for i, p in enumerate(loc)
            if not (p in union_tags and i > 0 and isinstance(loc[i - 1], int))
        ]
        where = ".".join(f"[{p}]" if isinstance(p, int) else str(p) for p in parts)
        where = where.replace(".[", "[")
        cause = err.get("ctx", {}).get("error")
        if isinstance(cause, InvalidInput):
            out.extend(
                Issue(field=_subfield(where, issue.field), value=issue.value, rule=issue.rule)
                for issue in cause.issues
            )
            continue
        value = err.get("input")
        if isinstance(value, dict | list):
            value = None
        msg = err["msg"].removeprefix("Value error, ")
        out.append(Issue(field=where or "(root)", value=value, rule=msg))
    return out


def _subfield(parent: str, child: str) -> str:
    if not parent:
        return child
    return parent + child if child.startswith("[") else f"{parent}.{child}"


def load_machine(spec: str | Path = "cfs") -> Machine:
    """Load a preset by name ("cfs", "sdt") or a user machine file (JSON, same format)."""
    if isinstance(spec, str) and spec in PRESETS:
        text = resources.files("core.machines").joinpath(f"{spec}.json").read_text("utf-8")
        source = f"preset {spec}"
    else:
        path = Path(spec)
        source = str(path)
        try:
            text = path.read_text("utf-8")
        except OSError as exc:
            raise InvalidInput(
                source,
                [Issue(field="(file)", value=str(path), rule=f"cannot be read: {exc.strerror}")],
            ) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidInput(
            source,
            [Issue(field=f"line {exc.lineno}", value=None, rule=f"not valid JSON: {exc.msg}")],
        ) from None
    return machine_from_dict(data, source=source)
