"""Request and response bodies of the REST API (the OpenAPI description at /docs comes from
these). Units as everywhere: s, G (units of g), rad in frames; degrees where a person reads."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from app.auth import Role
from app.catalog import ProfileEntry
from app.console import ActiveRun
from app.preview import Series
from app.realtime import LoopTiming
from app.recording import RecordingStatus
from app.safety import CONSOLE_ID_PATTERN, GStopStatus, WatchdogStatus
from app.store import AlarmChange, RunInfo
from app.telemetry import Frame, RunState
from core.report import PreflightReport
from core.trajectory import Phase


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Health(_Model):
    ok: bool
    """The real-time loop is running (the container's health check)."""
    state: RunState
    store_writable: bool
    view_running: bool
    loop: LoopTiming


class Session(_Model):
    role: Role


class ProfileCreated(_Model):
    id: str
    summary: ProfileEntry


class PlanResult(_Model):
    report: PreflightReport
    preview: Series
    """The planned run for plots, at most ~2000 points."""


class RunStatus(_Model):
    state: RunState
    phase: Phase | None
    t: float
    """Run time of the latest frame, s (0 when idle)."""
    run: ActiveRun | None
    latest: Frame | None
    alarms: list[str]
    loop: LoopTiming
    gstop: GStopStatus
    watchdog: WatchdogStatus
    recording: RecordingStatus | None


class StartRequest(_Model):
    profile_id: str = Field(min_length=1, max_length=200)
    trainee: str = Field(min_length=1, max_length=200)
    console_id: str | None = Field(default=None, pattern=CONSOLE_ID_PATTERN)
    """The console starting the run; it must then send heartbeats (or the header X-Console-Id)."""


class RunStarted(_Model):
    run: ActiveRun
    report: PreflightReport


class PlannedRun(_Model):
    run: ActiveRun
    report: PreflightReport
    preview: Series


class StopRequest(_Model):
    reason: str | None = Field(default=None, max_length=2000)


Command = Literal["hold", "resume", "abort", "estop", "reset"]


class CommandAccepted(_Model):
    command: Command
    state: RunState
    """The state when the command was accepted; the loop applies it at its next tick."""


class GStopReport(_Model):
    pressed: bool


class GStopResult(_Model):
    gstop: GStopStatus
    aborted_run: bool
    """This release aborted the active run."""


class HeartbeatRequest(_Model):
    console_id: str | None = Field(default=None, pattern=CONSOLE_ID_PATTERN)


class HeartbeatResult(_Model):
    watched: bool
    """This console's run is the one the watchdog watches."""


class RunDetail(_Model):
    run: RunInfo
    profile: dict[str, Any]
    """The profile JSON as it was when the run started."""
    machine: dict[str, Any]
    """The machine JSON as it was when the run started."""
    alarms: list[AlarmChange]
    """Every change of the active alarms over the stored frames."""


class NotesRequest(_Model):
    notes: str = Field(max_length=20_000)


class Replaying(_Model):
    run_id: int
    samples: int
