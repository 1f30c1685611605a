"""What the store hands out: immutable records and the errors it raises."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from typing import Literal

import numpy as np

from app.telemetry import RunState
from core.trajectory import PHASES, Phase

from ._codec import NO_PHASE, RUN_STATES

ProfileKind = Literal["json", "csv"]
Outcome = Literal["completed", "aborted", "estopped", "faulted", "interrupted"]
SeriesPick = Literal["every", "peak"]

G_THRESHOLDS = (4.0, 6.0, 8.0)
"""The run summary counts the time spent above each of these G (strictly above)."""


def utc_now() -> str:
    """Wall-clock time as stored: ISO 8601 UTC with milliseconds, "2026-05-09T07:35:25.123Z"."""
    return utc_text(datetime.now(UTC))


def utc_text(moment: datetime) -> str:
    """An aware datetime in the stored form (converted to UTC)."""
    return moment.astimezone(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class StoreError(RuntimeError):
    """The database cannot be opened, or is not a console database of this version."""


class StoreWriteError(StoreError):
    """A write was refused: read-only file or folder, disk full, I/O error. Nothing changed."""


class UnknownProfile(KeyError):
    """No uploaded profile has this id (built-ins are not in the store)."""

    def __init__(self, profile_id: object) -> None:
        super().__init__(profile_id)
        self.profile_id = profile_id

    def __str__(self) -> str:
        return f"no uploaded profile has the id {self.profile_id!r}"


class UnknownRun(KeyError):
    """No run has this id."""

    def __init__(self, run_id: object) -> None:
        super().__init__(run_id)
        self.run_id = run_id

    def __str__(self) -> str:
        return f"no run has the id {self.run_id!r}"


class RunAlreadyEnded(ValueError):
    """The run has an outcome already; it cannot end twice or record more telemetry."""

    def __init__(self, run_id: int, outcome: str, ended_at: str) -> None:
        super().__init__(f"run {run_id} already ended: {outcome} at {ended_at}")
        self.run_id = run_id
        self.outcome = outcome
        self.ended_at = ended_at


@dataclass(frozen=True)
class StoredProfile:
    """An uploaded profile: the validated profile JSON and the text the instructor uploaded."""

    id: str
    name: str
    kind: ProfileKind
    profile_json: str
    source: str
    """The uploaded file as it was (JSON or CSV text)."""
    created_at: str

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class RunSummary:
    """Figures of a run's stored telemetry, kept current while it is recorded.

    Times are frame counts times the interpolation period, s. `frames_lost` counts frames the
    recorder could not store (queue full or a failed write): when it is not 0 the figures describe
    the stored frames only.
    """

    frames: int
    frames_lost: int
    peak_g: float | None
    above_4g_s: float
    above_6g_s: float
    above_8g_s: float
    duration_s: float
    """Time covered by the stored frames (frames x period), s."""
    last_t: float | None
    """Run time of the last stored frame, s."""


@dataclass(frozen=True)
class RunInfo:
    """A run as the list shows it. `ended_at`/`outcome` are None while it is open."""

    id: int
    trainee: str
    profile_id: str
    machine_name: str
    started_at: str
    started_by: str
    ended_at: str | None
    outcome: Outcome | None
    aborted_by: str | None
    abort_reason: str | None
    notes: str
    summary: RunSummary

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class RunRecord(RunInfo):
    """A run with the snapshots taken at its start (JSON text)."""

    profile_json: str
    machine_json: str


@dataclass(frozen=True)
class AlarmChange:
    """From stored frame `frame` (run time `t`, s) on, the active alarms are `alarms`."""

    frame: int
    t: float
    alarms: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class RunSeries:
    """Stored frames of a run as arrays, one row per sample (every `stride`-th frame or the
    highest-G frame of each group of `stride`).

    Units as in the Frame: s, G (pilot frame), rad, rad/s, rad/s^2. `phase` holds codes into
    PHASES (-1: idle), `state` codes into RUN_STATES, `g_cmd` NaN where the frame had None.
    """

    frame: np.ndarray
    """Position of each sample among the run's stored frames, (n,)."""
    seq: np.ndarray
    t: np.ndarray
    state: np.ndarray
    phase: np.ndarray
    segment: np.ndarray
    g_cmd: np.ndarray
    g: np.ndarray
    felt: np.ndarray
    """gx, gy, gz, (n, 3)."""
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    q_cmd: np.ndarray
    w: np.ndarray
    coupling: np.ndarray
    stride: int

    def __len__(self) -> int:
        return len(self.t)

    def phase_names(self) -> list[Phase | None]:
        return [None if code == NO_PHASE else PHASES[code] for code in self.phase.tolist()]

    def state_names(self) -> list[RunState]:
        return [RUN_STATES[code] for code in self.state.tolist()]
