"""Run control: status, start, hold, resume, abort, E-stop, reset; the pilot's G-stop and the
console heartbeat."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Header, HTTPException

from app.api.deps import AnyRole, ConsoleDep, InstructorRole
from app.api.errors import responses
from app.api.models import (
    Command,
    CommandAccepted,
    GStopReport,
    GStopResult,
    HeartbeatRequest,
    HeartbeatResult,
    PlannedRun,
    RunStarted,
    RunStatus,
    StartRequest,
    StopRequest,
)
from app.console import Console
from app.preview import plan_series
from app.runner import RunRefused
from app.safety import CONSOLE_ID_PATTERN
from core.errors import InvalidInput, Issue

router = APIRouter(prefix="/api", tags=["run control"])

ConsoleIdHeader = Annotated[
    str | None,
    Header(
        alias="X-Console-Id",
        pattern=CONSOLE_ID_PATTERN,
        description="the console sending this (the dashboard's own id)",
    ),
]


@router.get("/run", response_model=RunStatus, responses=responses(401))
def run_status(console: ConsoleDep, _: AnyRole) -> RunStatus:
    """The machine now: state, phase, run time, the active run, the latest frame, alarms, loop
    timing, G-stop, watchdog and recording."""
    latest = console.runner.latest
    return RunStatus(
        state=console.runner.state,
        phase=latest.phase if latest else None,
        t=latest.t if latest else 0.0,
        run=console.active_run(),
        latest=latest,
        alarms=list(latest.alarms) if latest else [],
        loop=console.loop.timing(),
        gstop=console.gstop.status(),
        watchdog=console.watchdog.status(),
        recording=console.recording.status(),
    )


@router.post(
    "/run",
    status_code=202,
    response_model=RunStarted,
    responses=responses(401, 403, 404, 409, 422, 503),
)
def start_run(
    request: StartRequest,
    console: ConsoleDep,
    role: InstructorRole,
    console_header: ConsoleIdHeader = None,
) -> RunStarted:
    """Plan the profile from where the machine is and start it (202 once the loop has started
    it). 409 when the machine is not idle, the G-stop is released, or the plan fails (`violations`
    or `issues` say why). With a console id (body or X-Console-Id) the watchdog aborts the run
    when that console's heartbeats stop."""
    run, report = console.start_run(
        request.profile_id,
        trainee=request.trainee,
        by=role,
        console_id=request.console_id or console_header,
    )
    return RunStarted(run=run, report=report)


@router.get("/run/plan", response_model=PlannedRun, responses=responses(401, 404))
def run_plan(console: ConsoleDep, _: AnyRole) -> PlannedRun:
    """The plan of the run started last (active or not): report and preview series."""
    last = console.last_plan()
    if last is None:
        raise HTTPException(404, "no run has been started since the console started")
    run, planned, report = last
    return PlannedRun(run=run, report=report, preview=plan_series(planned.trajectory))


def _accepted(console: Console, command: Command) -> CommandAccepted:
    return CommandAccepted(command=command, state=console.runner.state)


@router.post(
    "/run/hold",
    status_code=202,
    response_model=CommandAccepted,
    responses=responses(401, 403, 409, 503),
)
def hold(console: ConsoleDep, role: InstructorRole) -> CommandAccepted:
    """Keep the present G until resume (during spin-up or the profile)."""
    console.runner.hold(by=role)
    return _accepted(console, "hold")


@router.post(
    "/run/resume",
    status_code=202,
    response_model=CommandAccepted,
    responses=responses(401, 403, 409, 503),
)
def resume(console: ConsoleDep, role: InstructorRole) -> CommandAccepted:
    """Continue the profile after a hold."""
    console.runner.resume(by=role)
    return _accepted(console, "resume")


@router.post(
    "/run/abort",
    status_code=202,
    response_model=CommandAccepted,
    responses=responses(401, 409, 503),
)
def abort(
    console: ConsoleDep, role: AnyRole, request: Annotated[StopRequest | None, Body()] = None
) -> CommandAccepted:
    """Abort the run: back to baseline at the abort rate, then to rest. Never refused while a
    run is active (instructor and observer); 409 when there is none."""
    reason = (request.reason if request else None) or f"aborted by the {role}"
    if not console.runner.abort(reason, by=role):
        raise RunRefused(f"there is no run to abort; the machine is {console.runner.state}")
    return _accepted(console, "abort")


@router.post(
    "/run/estop", status_code=202, response_model=CommandAccepted, responses=responses(401, 503)
)
def estop(
    console: ConsoleDep, role: AnyRole, request: Annotated[StopRequest | None, Body()] = None
) -> CommandAccepted:
    """Emergency stop: never refused (instructor and observer), also when idle. The machine
    stays in estop until reset."""
    console.runner.estop(by=role, reason=(request.reason if request else None) or "emergency stop")
    return _accepted(console, "estop")


@router.post(
    "/run/reset",
    status_code=202,
    response_model=CommandAccepted,
    responses=responses(401, 403, 409, 503),
)
def reset(console: ConsoleDep, role: InstructorRole) -> CommandAccepted:
    """Leave estop or fault once the arm is at rest (not in DESIGN.md's list: the dashboard
    needs it)."""
    console.runner.reset(by=role)
    return _accepted(console, "reset")


@router.post("/gstop", response_model=GStopResult, responses=responses(401))
def gstop(report: GStopReport, console: ConsoleDep, _: AnyRole) -> GStopResult:
    """The pilot's G-stop grip: `pressed` false during a run aborts it ("pilot released the
    G-stop"); while released, no run starts. Any token (the grip's adapter may use the observer's:
    a release can only stop a run)."""
    aborted = console.gstop.report(report.pressed)
    return GStopResult(gstop=console.gstop.status(), aborted_run=aborted)


@router.post("/heartbeat", response_model=HeartbeatResult, responses=responses(401, 403, 422))
def heartbeat(
    console: ConsoleDep,
    _: InstructorRole,
    request: Annotated[HeartbeatRequest | None, Body()] = None,
    console_header: ConsoleIdHeader = None,
) -> HeartbeatResult:
    """The console is still there (body `console_id` or header X-Console-Id). Send one at least
    every `watchdog.timeout_s` / 3 while a run from this console is active."""
    console_id = (request.console_id if request else None) or console_header
    if console_id is None:
        issue = Issue(
            "console_id", None, "a heartbeat names its console: console_id or X-Console-Id"
        )
        raise InvalidInput("heartbeat", [issue])
    return HeartbeatResult(watched=console.watchdog.beat(console_id))
