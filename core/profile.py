"""G-profiles: the profile JSON of DESIGN.md (version 1), CSV profiles, and the commanded G.

A profile says what the pilot should feel over time: G magnitude at the reference point, plus the
wanted lateral (gy) and transverse (gx) components in the pilot frame (x face to back, y left to
right, z head to pelvis). It starts and ends at `baseline_g`; in between, segments ramp, hold or
follow a table. Outside tables gy and gx are the profile's constants; a table may vary them but
starts and ends at those constants, so the wanted force never jumps.

Validation happens in three layers, each reporting every problem it finds as located `Issue`s:
per-field (types, finiteness, signs, table times and lengths; numbers must be numbers, not strings
or booleans), then a walk over the segments (the current G, zero-length ramps, table starts, the
total size and duration), which needs valid fields and so runs only once they are; then, against
a given machine, `check_against` (G range, onset rate, yaw). A `Profile` always passed the first
two, however it was made.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    ValidationError,
    field_validator,
    model_validator,
)

from core.errors import InvalidInput, Issue
from core.machine import Machine, MachineKind, issues_from_validation

MAX_SEGMENTS = 1_000
MAX_TABLE_POINTS = 100_000
"""Table points of all table segments together."""
MAX_DURATION_S = 7_200.0
"""Two hours: the sum of the segment durations (the return ramp to baseline not counted)."""
G_TOLERANCE = 1e-9
"""G difference below which two values count as equal (table starts, zero-length ramps)."""
MIN_STEP_S = 1e-6
"""Shortest ramp, hold or table step: shorter ones are jumps, and knot times must stay apart."""
MAX_LISTED_ISSUES = 100
"""An error lists at most this many problems, then says how many more there were."""

SEGMENT_TYPES = ("ramp", "hold", "table")

Finite = Annotated[float, Strict(), Field(allow_inf_nan=False)]
Positive = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
# On a centrifuge the felt G is at least the 1 G of gravity, and 1 G itself means an arm at rest,
# where G cannot be controlled: every G a profile asks for is above 1.
AboveOneG = Annotated[float, Strict(), Field(gt=1, allow_inf_nan=False)]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Ramp(_Frozen):
    """Go from the current G to `to_g` at `rate_g_s` (G/s, positive whichever the direction)."""

    type: Literal["ramp"]
    to_g: AboveOneG
    rate_g_s: Positive


class Hold(_Frozen):
    """Keep the current G for `duration_s` seconds."""

    type: Literal["hold"]
    duration_s: Annotated[float, Strict(), Field(ge=MIN_STEP_S, allow_inf_nan=False)]


class Table(_Frozen):
    """Piecewise-linear G (and optionally gy, gx in G) at times `t_s` from the segment start."""

    type: Literal["table"]
    t_s: tuple[Finite, ...] = Field(min_length=2)
    g: tuple[AboveOneG, ...] = Field(min_length=2)
    gy: tuple[Finite, ...] | None = None
    gx: tuple[Finite, ...] | None = None

    @field_validator("t_s")
    @classmethod
    def _times(cls, t_s: tuple[float, ...]) -> tuple[float, ...]:
        issues = []
        if t_s[0] != 0:
            issues.append(Issue("[0]", t_s[0], "must be 0: times count from the segment start"))
        issues += _each(
            np.flatnonzero(np.diff(t_s) < MIN_STEP_S) + 1,
            lambda k: Issue(
                f"[{k}]",
                t_s[k],
                f"must be at least {MIN_STEP_S:g} s above the time before it "
                f"({t_s[k - 1]:.6g} s): times strictly increase",
            ),
        )
        if issues:
            raise InvalidInput("t_s", _capped(issues))
        return t_s

    @model_validator(mode="after")
    def _lengths(self) -> Table:
        n = len(self.t_s)
        issues = [
            Issue(name, None, f"has {len(values)} values and t_s has {n}: one per time")
            for name in ("g", "gy", "gx")
            if (values := getattr(self, name)) is not None and len(values) != n
        ]
        if issues:
            raise InvalidInput("table", issues)
        return self

    @property
    def duration_s(self) -> float:
        return self.t_s[-1]


Segment = Annotated[Ramp | Hold | Table, Field(discriminator="type")]


class Profile(_Frozen):
    """A G-profile (DESIGN.md, "Profile JSON (version 1)"). G in units of g, times in s."""

    version: Literal[1] = 1
    name: str = Field(min_length=1, max_length=200)
    description: str = Field(default="", max_length=10_000)
    source: str | None = Field(default=None, max_length=10_000)
    """Where the profile comes from (the reference a built-in follows)."""
    machine: MachineKind | None = None
    """The machine kind the profile is written for; None: any."""
    baseline_g: AboveOneG
    gy: Finite = 0.0
    gx: Finite = 0.0
    yaw_rate_deg_s: Finite = 0.0
    """SDT only: gondola yaw rate relative to the arm, deg/s, for the whole profile."""
    segments: tuple[Segment, ...] = Field(max_length=MAX_SEGMENTS)

    @field_validator("version", mode="before")
    @classmethod
    def _version_is_a_number(cls, v: object) -> object:
        if isinstance(v, bool):
            raise ValueError("must be the number 1")
        return v

    @model_validator(mode="after")
    def _walk(self) -> Profile:
        issues = _walk_issues(self)
        if issues:
            raise InvalidInput(f"profile {self.name!r}", _capped(issues))
        return self

    def to_json(self) -> str:
        """The profile JSON of DESIGN.md (unset optional fields left out)."""
        return self.model_dump_json(exclude_none=True, indent=2)


def _walk_issues(profile: Profile) -> list[Issue]:
    """Checks that follow the current G through the segments, and the total size and duration."""
    issues = []
    # Counted here, not by pydantic, which would also report a list whose items all failed.
    if not profile.segments:
        issues.append(Issue("segments", None, "a profile needs at least one segment"))
    if profile.machine == "cfs" and profile.yaw_rate_deg_s != 0:
        issues.append(
            Issue("yaw_rate_deg_s", profile.yaw_rate_deg_s, "must be 0 for a CFS (no yaw axis)")
        )
    current = profile.baseline_g
    duration = 0.0
    points = 0
    for i, seg in enumerate(profile.segments):
        where = f"segments[{i}]"
        if isinstance(seg, Ramp):
            if abs(seg.to_g - current) <= G_TOLERANCE:
                issues.append(
                    Issue(
                        f"{where}.to_g",
                        seg.to_g,
                        f"equals the current G ({current:.6g}) at the segment start: "
                        "a zero-length ramp",
                    )
                )
            elif abs(seg.to_g - current) / seg.rate_g_s < MIN_STEP_S:
                issues.append(
                    Issue(
                        f"{where}.rate_g_s",
                        seg.rate_g_s,
                        f"from {current:.6g} G to {seg.to_g:.6g} G lasts under {MIN_STEP_S:g} s: "
                        "a jump, not a ramp",
                    )
                )
            duration += abs(seg.to_g - current) / seg.rate_g_s
            current = seg.to_g
        elif isinstance(seg, Hold):
            duration += seg.duration_s
        else:
            if abs(seg.g[0] - current) > G_TOLERANCE:
                issues.append(
                    Issue(
                        f"{where}.g[0]",
                        seg.g[0],
                        f"must equal the current G ({current:.6g}) at the segment start",
                    )
                )
            for name in ("gy", "gx"):
                issues.extend(_table_force_ends(seg, name, getattr(profile, name), where))
            duration += seg.duration_s
            points += len(seg.t_s)
            current = seg.g[-1]
    if points > MAX_TABLE_POINTS:
        issues.append(
            Issue("segments", points, f"table points in total: at most {MAX_TABLE_POINTS}")
        )
    if duration > MAX_DURATION_S:
        issues.append(
            Issue(
                "segments",
                duration,
                f"s of segments in total: at most {MAX_DURATION_S:g} s "
                f"({MAX_DURATION_S / 3600:g} h)",
            )
        )
    return issues


def _table_force_ends(seg: Table, name: str, constant: float, where: str) -> list[Issue]:
    values = getattr(seg, name)
    if values is None:
        return []
    out = []
    for k, end in ((0, "start"), (len(values) - 1, "end")):
        if abs(values[k] - constant) > G_TOLERANCE:
            out.append(
                Issue(
                    f"{where}.{name}[{k}]",
                    values[k],
                    f"must {end} at the profile's {name} ({constant:.6g} G), which holds "
                    "outside tables: the wanted force may not jump",
                )
            )
    return out


_MORE = "(more)"


def _each(indices: np.ndarray, issue: Callable[[int], Issue]) -> list[Issue]:
    """The issue of each offending index, made only for as many as an error will list."""
    out = [issue(int(k)) for k in indices[:MAX_LISTED_ISSUES]]
    if len(indices) > MAX_LISTED_ISSUES:
        out.append(Issue(_MORE, len(indices) - MAX_LISTED_ISSUES, "further problems not listed"))
    return out


def _capped(issues: list[Issue]) -> list[Issue]:
    """At most MAX_LISTED_ISSUES issues, then one that counts the rest (merging earlier counts)."""
    listed = [i for i in issues if not i.field.endswith(_MORE)]
    hidden = sum(i.value for i in issues if i.field.endswith(_MORE) and isinstance(i.value, int))
    hidden += max(0, len(listed) - MAX_LISTED_ISSUES)
    if not hidden:
        return listed
    return [*listed[:MAX_LISTED_ISSUES], Issue(_MORE, hidden, "further problems not listed")]


# Machine-dependent checks ----------------------------------------------------------------------


def check_against(profile: Profile, machine: Machine) -> list[Issue]:
    """Every reason this machine may not fly this profile as written (empty: none).

    G range, onset rates and the yaw program; what the axes can do along the way is the planner's.
    """
    issues = []
    if profile.machine is not None and profile.machine != machine.kind:
        issues.append(
            Issue(
                "machine",
                profile.machine,
                f"the profile is written for the kind {profile.machine!r}; this machine "
                f"({machine.name}) is of the kind {machine.kind!r}",
            )
        )
    if profile.baseline_g < machine.min_baseline_g:
        issues.append(
            Issue(
                "baseline_g",
                profile.baseline_g,
                f"{profile.baseline_g:.6g} G is below this machine's lowest baseline of "
                f"{machine.min_baseline_g:g} G",
            )
        )
    elif profile.baseline_g > machine.max_g:
        issues.append(_above_max_g("baseline_g", profile.baseline_g, machine))
    onset = machine.max_onset_g_s
    for i, seg in enumerate(profile.segments):
        where = f"segments[{i}]"
        if isinstance(seg, Ramp):
            issues.extend(_g_range(f"{where}.to_g", seg.to_g, machine))
            if seg.rate_g_s > onset:
                issues.append(
                    Issue(
                        f"{where}.rate_g_s",
                        seg.rate_g_s,
                        f"{seg.rate_g_s:.6g} G/s is above this machine's max onset of "
                        f"{onset:g} G/s",
                    )
                )
        elif isinstance(seg, Table):
            g = np.asarray(seg.g)
            outside = (g > machine.max_g) | (g < machine.min_baseline_g)
            outside[0] = False  # g[0] is the current G, already checked where it was reached
            issues += _each(
                np.flatnonzero(outside),
                lambda k, where=where, seg=seg: _g_range(f"{where}.g[{k}]", seg.g[k], machine)[0],
            )
            slopes = np.abs(np.diff(g) / np.diff(np.asarray(seg.t_s)))
            # A slope of a table is a quotient of two rounded numbers: a table written at exactly
            # the max onset must not be refused for its last bit.
            issues += _each(
                np.flatnonzero(slopes > onset * (1.0 + 1e-9)) + 1,
                lambda k, where=where, seg=seg, slopes=slopes: Issue(
                    f"{where}.g[{k}]",
                    seg.g[k],
                    f"{slopes[k - 1]:.6g} G/s from g[{k - 1}] is above this machine's max "
                    f"onset of {onset:g} G/s",
                ),
            )
    issues.extend(_yaw_issues(profile, machine))
    return _capped(issues)


def _g_range(field: str, g: float, machine: Machine) -> list[Issue]:
    if g > machine.max_g:
        return [_above_max_g(field, g, machine)]
    if g < machine.min_baseline_g:
        return [
            Issue(
                field,
                g,
                f"{g:.6g} G is below this machine's lowest controllable G of "
                f"{machine.min_baseline_g:g} G",
            )
        ]
    return []


def _above_max_g(field: str, g: float, machine: Machine) -> Issue:
    return Issue(field, g, f"{g:.6g} G is above this machine's max G of {machine.max_g:g} G")


def _yaw_issues(profile: Profile, machine: Machine) -> list[Issue]:
    rate = profile.yaw_rate_deg_s
    if rate == 0:
        return []
    if not machine.has_yaw:
        return [
            Issue(
                "yaw_rate_deg_s",
                rate,
                f"this machine ({machine.name}) has no yaw axis: must be 0",
            )
        ]
    axis = machine.axes[machine.index("yaw")]
    if abs(rate) > axis.max_vel_deg_s:
        return [
            Issue(
                "yaw_rate_deg_s",
                rate,
                f"{abs(rate):.6g} deg/s is above the yaw axis' max velocity of "
                f"{axis.max_vel_deg_s:g} deg/s",
            )
        ]
    if axis.continuous:
        return []
    # The gondola yaws from its park angle (0) at this rate for the profile and its return ramp.
    duration = piecewise(profile, return_rate_g_s=machine.default_offset_rate_g_s).duration
    travel = rate * duration
    assert axis.min_deg is not None and axis.max_deg is not None
    if axis.min_deg <= travel <= axis.max_deg:
        return []
    return [
        Issue(
            "yaw_rate_deg_s",
            rate,
            f"yaws the gondola {travel:.6g} deg in {duration:.6g} s (profile and return to "
            f"baseline), outside the yaw axis range [{axis.min_deg:g}, {axis.max_deg:g}] deg",
        )
    ]


# The commanded G as a function of time ---------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Piecewise:
    """The commanded G, gy, gx: linear between knots at times `t` (s from the profile start).

    t, g, gy, gx: (K,) with t[0] = 0 and t strictly increasing; segment: (K-1,), the profile
    segment each interval belongs to (len(segments) for the return ramp to baseline).
    """

    t: np.ndarray
    g: np.ndarray
    gy: np.ndarray
    gx: np.ndarray
    segment: np.ndarray

    def __post_init__(self) -> None:
        for name in ("t", "g", "gy", "gx", "segment"):
            getattr(self, name).setflags(write=False)

    @property
    def duration(self) -> float:
        """From the profile start to the end of the return to baseline, s."""
        return float(self.t[-1])

    @property
    def peak_g(self) -> float:
        return float(self.g.max())


def piecewise(profile: Profile, *, return_rate_g_s: float) -> Piecewise:
    """Knots of the commanded G; a return ramp at `return_rate_g_s` if it ends off baseline."""
    if not (math.isfinite(return_rate_g_s) and return_rate_g_s > 0):
        raise ValueError(f"return_rate_g_s = {return_rate_g_s!r} must be a positive number")
    n_seg = len(profile.segments)
    t, g, gy, gx, seg_of = [np.zeros(1)], [[profile.baseline_g]], [[profile.gy]], [[profile.gx]], []
    now, current = 0.0, profile.baseline_g

    def add(times: np.ndarray, values: np.ndarray, index: int, table: Table | None = None) -> None:
        nonlocal now, current
        t.append(times)
        g.append(values)
        for out, name in ((gy, "gy"), (gx, "gx")):
            given = None if table is None else getattr(table, name)
            out.append(np.full(len(times), getattr(profile, name)) if given is None else given[1:])
        seg_of.append(np.full(len(times), index))
        now, current = float(times[-1]), float(values[-1])

    for i, seg in enumerate(profile.segments):
        if isinstance(seg, Ramp):
            add(np.array([now + abs(seg.to_g - current) / seg.rate_g_s]), np.array([seg.to_g]), i)
        elif isinstance(seg, Hold):
            add(np.array([now + seg.duration_s]), np.array([current]), i)
        else:
            add(now + np.asarray(seg.t_s[1:]), np.asarray(seg.g[1:]), i, seg)
    if abs(current - profile.baseline_g) > G_TOLERANCE:
        back = abs(current - profile.baseline_g) / return_rate_g_s
        add(np.array([now + back]), np.array([profile.baseline_g]), n_seg)
    return Piecewise(
        t=np.concatenate(t),
        g=np.concatenate([np.asarray(v, dtype=float) for v in g]),
        gy=np.concatenate([np.asarray(v, dtype=float) for v in gy]),
        gx=np.concatenate([np.asarray(v, dtype=float) for v in gx]),
        segment=np.concatenate(seg_of).astype(np.int64),
    )


def evaluate(pw: Piecewise, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Commanded (g, gy, gx) at times `t` (s from the profile start); the end values outside."""
    return np.interp(t, pw.t, pw.g), np.interp(t, pw.t, pw.gy), np.interp(t, pw.t, pw.gx)


def segment_at(pw: Piecewise, t: np.ndarray | float) -> np.ndarray:
    """Segment index at times `t`; -1 before 0 and after the end. A knot starts its interval."""
    t = np.asarray(t, dtype=float)
    k = np.clip(np.searchsorted(pw.t, t, side="right") - 1, 0, len(pw.segment) - 1)
    inside = (t >= 0) & (t <= pw.duration)
    return np.where(inside, pw.segment[k], -1)


# Parsing ---------------------------------------------------------------------------------------


def profile_from_dict(data: object, *, source: str) -> Profile:
    """Validate decoded JSON; InvalidInput lists every located problem."""
    if not isinstance(data, dict):
        raise InvalidInput(
            source, [Issue("(root)", None, f"must be a JSON object, not {_json_type(data)}")]
        )
    try:
        return Profile.model_validate(data)
    except ValidationError as exc:
        issues = issues_from_validation(exc, union_tags=SEGMENT_TYPES)
        raise InvalidInput(source, _capped(issues)) from None


def parse_profile_json(data: str | bytes, *, source: str) -> Profile:
    """Parse the profile JSON of DESIGN.md (UTF-8; a byte-order mark is allowed)."""
    text = _text(data, source=source)
    try:
        decoded = json.loads(text)
    except json.JSONDecodeError as exc:
        issue = Issue(f"line {exc.lineno}, column {exc.colno}", None, f"not valid JSON: {exc.msg}")
        raise InvalidInput(source, [issue]) from None
    except RecursionError:
        raise InvalidInput(source, [Issue("(file)", None, "nested too deeply")]) from None
    except ValueError as exc:  # e.g. an integer longer than Python's digit limit
        raise InvalidInput(source, [Issue("(file)", None, f"not valid JSON: {exc}")]) from None
    return profile_from_dict(decoded, source=source)


def _text(data: str | bytes, *, source: str) -> str:
    if isinstance(data, str):
        return data.removeprefix("\ufeff")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        issue = Issue("(file)", None, f"not UTF-8 text (byte {exc.start}: {exc.reason})")
        raise InvalidInput(source, [issue]) from None


def _json_type(value: object) -> str:
    names = {list: "an array", str: "a string", bool: "a boolean", int: "a number"}
    if value is None:
        return "null"
    return names.get(type(value), "a number")


CSV_COLUMNS = ("t_s", "g", "gy", "gx")
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_TABLE_FIELD = re.compile(r"segments\[0\]\.(t_s|g|gy|gx)\[(\d+)\]")


def parse_profile_csv(text: str | bytes, *, name: str, source: str) -> Profile:
    """A CSV profile (DESIGN.md): header t_s,g[,gy][,gx], one row per time, first row at t_s = 0.

    The first row's g is the baseline (and its gy, gx the profile's); the rows become one table
    segment. Problems are located as "line N: column".
    """
    lines = _text(text, source=source).splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise InvalidInput(source, [Issue("line 1", None, "empty: a CSV profile starts t_s,g")])
    if len(lines) - 1 > MAX_TABLE_POINTS:
        # Refused before parsing a million rows only to count them.
        raise InvalidInput(
            source,
            [Issue("(file)", len(lines) - 1, f"rows: at most {MAX_TABLE_POINTS} table points")],
        )
    issues: list[Issue] = []
    header = [_cell(c) for c in lines[0].split(",")]
    columns = _csv_columns(header, issues)
    if "t_s" not in columns or "g" not in columns:
        raise InvalidInput(source, issues)
    rows: list[tuple[int, dict[str, float]]] = []
    for number, line in enumerate(lines[1:], start=2):
        row = _csv_row(number, line, header, columns, issues)
        if row is not None:
            rows.append((number, row))
    if len(rows) < 2:
        issues.append(Issue("(file)", None, f"{len(rows)} usable row(s): a table needs at least 2"))
        raise InvalidInput(source, _capped(issues))
    table: dict[str, object] = {"type": "table"}
    for col in columns:
        table[col] = [row[col] for _, row in rows]
    first = rows[0][1]
    data = {
        "name": name,
        "baseline_g": first["g"],
        "gy": first.get("gy", 0.0),
        "gx": first.get("gx", 0.0),
        "segments": [table],
    }
    try:
        profile = Profile.model_validate(data)
    except ValidationError as exc:
        line_of = [number for number, _ in rows]
        for issue in issues_from_validation(exc, union_tags=SEGMENT_TYPES):
            located = Issue(_csv_field(issue.field, line_of), issue.value, issue.rule)
            if located not in issues:
                issues.append(located)
    if issues:
        raise InvalidInput(source, _capped(issues))
    return profile


def _cell(text: str) -> str:
    text = text.strip()
    if len(text) >= 2 and text[0] == text[-1] == '"':
        return text[1:-1].strip()
    return text


def _csv_columns(header: list[str], issues: list[Issue]) -> dict[str, int]:
    columns: dict[str, int] = {}
    for position, col in enumerate(header):
        if col in columns:
            issues.append(Issue("line 1", col, "the column appears twice"))
        elif col in CSV_COLUMNS:
            columns[col] = position
        else:
            issues.append(
                Issue("line 1", col, "unknown column: the header is t_s,g with optional gy, gx")
            )
    for required in ("t_s", "g"):
        if required not in columns:
            issues.append(Issue("line 1", None, f"the header has no {required} column"))
    return columns


def _csv_row(
    number: int, line: str, header: list[str], columns: dict[str, int], issues: list[Issue]
) -> dict[str, float] | None:
    cells = [_cell(c) for c in line.split(",")]
    if not line.strip():
        issues.append(Issue(f"line {number}", None, "blank line inside the table"))
        return None
    if len(cells) != len(header):
        issues.append(
            Issue(f"line {number}", line, f"has {len(cells)} fields, the header {len(header)}")
        )
        return None
    row = {}
    for col, position in columns.items():
        cell = cells[position]
        value = float(cell) if _NUMBER.fullmatch(cell) else None
        if value is not None and math.isfinite(value):
            row[col] = value
        elif value is not None or cell.lower().lstrip("+-") in ("nan", "inf", "infinity"):
            issues.append(Issue(f"line {number}: {col}", cell, "must be a finite number"))
        else:
            issues.append(Issue(f"line {number}: {col}", cell, "not a number"))
    return row if len(row) == len(columns) else None


def _csv_field(field: str, line_of: list[int]) -> str:
    """Where a model issue of the CSV's profile sits in the file."""
    match = _TABLE_FIELD.fullmatch(field)
    if match:
        return f"line {line_of[int(match[2])]}: {match[1]}"
    if field in ("baseline_g", "gy", "gx"):
        return f"line {line_of[0]}: {'g' if field == 'baseline_g' else field}"
    if field.startswith("segments[0]."):
        return f"column {field.removeprefix('segments[0].')}"
    return "(file)"
