"""A run to scrub through in the view while the machine is idle: a plan or a recorded run.

Both become the same `Timeline`: times (s), joints (rad), felt G (pilot frame, G), phase names and
the head's path in the base frame (for the trail), one row per sample.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from core import kinematics as kin
from core.errors import InvalidInput, Issue
from core.machine import Machine
from core.trajectory import PHASES, Trajectory

TimelineKind = Literal["plan", "replay"]


@dataclass(frozen=True, eq=False)
class Timeline:
    """Samples of one run. t (N,) strictly increasing, q (N, n_axes), felt (N, 3), head (N, 3)."""

    kind: TimelineKind
    title: str
    t: np.ndarray
    q: np.ndarray
    felt: np.ndarray
    phase: tuple[str, ...]
    head: np.ndarray

    @property
    def start(self) -> float:
        return float(self.t[0])

    @property
    def end(self) -> float:
        return float(self.t[-1])

    def index_at(self, time: float) -> int:
        """The last sample at or before `time` (the first one before the start)."""
        i = int(np.searchsorted(self.t, time, side="right")) - 1
        return min(max(i, 0), len(self.t) - 1)

    def trail(self, i: int, seconds: float, *, spacing_s: float) -> np.ndarray:
        """Head positions (M, 3) from `seconds` before sample i up to it, one every `spacing_s`
        (about the live trail's density), from the window's first sample to exactly sample i."""
        first = int(np.searchsorted(self.t, self.t[i] - seconds, side="left"))
        picked = np.searchsorted(self.t, np.arange(self.t[i], self.t[first], -spacing_s))
        return self.head[np.unique(np.clip(np.append(picked, first), first, i))]


def from_trajectory(trajectory: Trajectory, *, title: str) -> Timeline:
    """A planned run as a timeline (its felt G is the plan's, derived from q, dq, ddq)."""
    machine = trajectory.machine
    if len(trajectory) == 0:
        raise InvalidInput("preview", [Issue("t", 0, "the trajectory has no samples")])
    return Timeline(
        kind="plan",
        title=title,
        t=np.asarray(trajectory.t, dtype=float),
        q=np.asarray(trajectory.q, dtype=float),
        felt=np.asarray(trajectory.felt, dtype=float),
        phase=tuple(trajectory.phase_names()),
        head=_head_path(machine, trajectory.q),
    )


def from_run(
    machine: Machine,
    t: np.ndarray,
    q: np.ndarray,
    felt: np.ndarray,
    phase: Sequence[str] | np.ndarray,
    *,
    title: str,
) -> Timeline:
    """A recorded run: times (s), actual joints (rad), felt G (pilot frame) and phases (names
    or PHASES codes), as stored. InvalidInput names every array that does not fit."""
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    felt = np.asarray(felt, dtype=float)
    issues: list[Issue] = []
    n = len(t) if t.ndim == 1 else -1
    if n < 1:
        issues.append(Issue("t", None, f"must be a non-empty 1-D array, got shape {t.shape}"))
    else:
        if not np.all(np.isfinite(t)):
            issues.append(Issue("t", None, "must be finite"))
        elif n > 1 and not np.all(np.diff(t) > 0):
            k = int(np.argmin(np.diff(t) > 0)) + 1
            issues.append(Issue(f"t[{k}]", float(t[k]), f"must exceed t[{k - 1}] = {t[k - 1]:g}"))
    for name, arr, width in (("q", q, machine.n_axes), ("felt", felt, 3)):
        if arr.shape != (max(n, 0), width):
            issues.append(
                Issue(name, None, f"must have shape ({max(n, 0)}, {width}), got {arr.shape}")
            )
        elif not np.all(np.isfinite(arr)):
            issues.append(Issue(name, None, "must be finite"))
    names = _phase_names(phase, issues)
    if len(names) != max(n, 0) and not any(i.field.startswith("phase") for i in issues):
        issues.append(Issue("phase", None, f"must have {max(n, 0)} entries, got {len(names)}"))
    if issues:
        raise InvalidInput("replay", issues)
    return Timeline(
        kind="replay", title=title, t=t, q=q, felt=felt, phase=names, head=_head_path(machine, q)
    )


def _phase_names(phase: Sequence[str] | np.ndarray, issues: list[Issue]) -> tuple[str, ...]:
    names = []
    for i, p in enumerate(phase):
        if isinstance(p, str):
            ok, name = p in PHASES, p
        else:
            try:
                code = int(p)
            except (TypeError, ValueError):
                code = -1
            ok = code == p and 0 <= code < len(PHASES)
            name = PHASES[code] if ok else str(p)
        if not ok:
            issues.append(Issue(f"phase[{i}]", p, f"must be one of {list(PHASES)} or its code"))
            break
        names.append(name)
    return tuple(names)


def _head_path(machine: Machine, q: np.ndarray) -> np.ndarray:
    return kin.body_point_position(machine, q, machine.body_points_m["head"])
