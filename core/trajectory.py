"""A run sampled every interpolation period, and the trajectory CSV of DESIGN.md.

`Trajectory` is what the planner produces and the runner plays: joint positions, velocities and
accelerations of every axis at each 5 ms sample, with the phase, the profile segment and the G the
profile asks for. Felt quantities are derived from (q, dq, ddq) by `core.kinematics`, never stored
apart from them, so a CSV row's g, gx, gy, gz are always those of its own q, dq, ddq.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal, TextIO

import numpy as np

from core import kinematics as kin
from core.machine import Machine

Phase = Literal["spinup", "profile", "hold", "abort", "estop", "spindown"]
PHASES: tuple[Phase, ...] = ("spinup", "profile", "hold", "abort", "estop", "spindown")
"""Phase codes: a trajectory stores `PHASES.index(phase)` per sample."""

NO_SEGMENT = -1


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Joint motion sampled every `dt` seconds from `t[0]`.

    q, dq, ddq: (N, n_axes) in rad, rad/s, rad/s^2. phase: (N,) codes into PHASES. segment: (N,)
    profile segment index or -1. g_cmd: (N,) the G the profile asks for as written, NaN outside the
    profile phase.
    """

    machine: Machine
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    phase: np.ndarray
    segment: np.ndarray
    g_cmd: np.ndarray
    felt: np.ndarray = field(init=False, repr=False)
    """Felt G (N, 3), pilot frame, derived from q, dq, ddq."""

    def __post_init__(self) -> None:
        n = len(self.t)
        for name in ("q", "dq", "ddq"):
            arr = getattr(self, name)
            if arr.shape != (n, self.machine.n_axes):
                raise ValueError(f"{name} has shape {arr.shape}, want {(n, self.machine.n_axes)}")
        for name in ("phase", "segment", "g_cmd"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name} has shape {getattr(self, name).shape}, want {(n,)}")
        object.__setattr__(self, "felt", kin.felt_g(self.machine, self.q, self.dq, self.ddq))

    def __len__(self) -> int:
        return len(self.t)

    @property
    def dt(self) -> float:
        return self.machine.interpolation_period_s

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    @property
    def g(self) -> np.ndarray:
        """|G| at the reference point, (N,)."""
        return np.linalg.norm(self.felt, axis=-1)

    def omega(self) -> np.ndarray:
        """Felt angular velocity (N, 3), pilot frame, rad/s."""
        return kin.felt_angular_velocity(self.machine, self.q, self.dq)

    def phase_names(self) -> list[Phase]:
        return [PHASES[int(code)] for code in self.phase]


def csv_columns(n_axes: int, *, commanded: bool = False) -> list[str]:
    """Header of the trajectory CSV (DESIGN.md); simulate adds q1_cmd..qN_cmd."""
    joints = range(1, n_axes + 1)
    cols = ["t", "phase", "segment", "g_cmd", "g", "gx", "gy", "gz"]
    cols += [f"q{i}" for i in joints] + [f"dq{i}" for i in joints] + [f"ddq{i}" for i in joints]
    cols += ["wx", "wy", "wz"]
    if commanded:
        cols += [f"q{i}_cmd" for i in joints]
    return cols


def write_csv(
    out: TextIO,
    machine: Machine,
    *,
    t: np.ndarray,
    phase: Sequence[str] | np.ndarray,
    segment: np.ndarray,
    g_cmd: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    q_cmd: np.ndarray | None = None,
    felt: np.ndarray | None = None,
    omega: np.ndarray | None = None,
    g: np.ndarray | None = None,
) -> None:
    """Write trajectory CSV rows.

    `phase` holds names or PHASES codes; `q_cmd` (commanded joints) adds the simulate columns.
    g, gx, gy, gz and wx, wy, wz are computed from q, dq, ddq unless given as `felt` (N, 3) and
    `omega` (N, 3), and g as `g` (N,): recorded telemetry passes the values the loop computed, so
    an export repeats exactly what clients were sent.
    """
    if felt is None:
        felt = kin.felt_g(machine, q, dq, ddq)
    if omega is None:
        omega = kin.felt_angular_velocity(machine, q, dq)
    if g is None:
        g = np.linalg.norm(felt, axis=-1)
    names = [PHASES[int(p)] if not isinstance(p, str) else p for p in phase]
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(csv_columns(machine.n_axes, commanded=q_cmd is not None))
    blocks = [q, dq, ddq, omega] + ([q_cmd] if q_cmd is not None else [])
    numbers = np.column_stack([g, felt, *blocks])
    for i in range(len(t)):
        cmd = "" if not np.isfinite(g_cmd[i]) else repr(float(g_cmd[i]))
        writer.writerow(
            [repr(float(t[i])), names[i], int(segment[i]), cmd, *map(repr, numbers[i].tolist())]
        )


def trajectory_csv(trajectory: Trajectory) -> str:
    """The whole trajectory as CSV text."""
    buf = io.StringIO()
    write_csv(
        buf,
        trajectory.machine,
        t=trajectory.t,
        phase=trajectory.phase,
        segment=trajectory.segment,
        g_cmd=trajectory.g_cmd,
        q=trajectory.q,
        dq=trajectory.dq,
        ddq=trajectory.ddq,
    )
    return buf.getvalue()


def read_csv(text: str | Iterable[str]) -> dict[str, np.ndarray | list[str]]:
    """Parse a trajectory CSV into columns (numbers as float arrays, phase as names)."""
    lines = text.splitlines() if isinstance(text, str) else list(text)
    reader = csv.DictReader(lines)
    rows = list(reader)
    out: dict[str, np.ndarray | list[str]] = {}
    for name in reader.fieldnames or []:
        values = [row[name] for row in rows]
        if name == "phase":
            out[name] = values
        else:
            out[name] = np.array([float(v) if v != "" else np.nan for v in values])
    return out
