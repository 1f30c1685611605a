"""The running console: store, the motion process (runner and real-time loop), recording, safety
inputs, telemetry hub and 3D view, with the one transaction that starts a run.

Starting a run: under one lock, check the machine may start (idle, loop running, G-stop held),
plan from where the machine is, create the run record and its recorder, hand the plan to the
runner and wait for the loop's "started" (one tick). A second start waits for the lock and is then
refused because a run is active, so two simultaneous starts give one run and one refusal, and no
run record is made for a start that is refused.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict

from app.catalog import Catalog
from app.config import ServiceConfig
from app.motion import MotionProcess, MotionUnavailable
from app.recording import ALARM_KEY, Recording
from app.runner import RunEvent, RunRefused
from app.safety import GStop, Watchdog
from app.scene import SceneView
from app.store import Store, StoreError
from app.ws import TelemetryHub
from core.errors import InvalidInput, Issue
from core.planner import Plan, plan
from core.report import PreflightReport, ViolationReport, preflight

log = logging.getLogger(__name__)

START_TIMEOUT_S = 5.0
"""A start the loop has not taken this long after it was handed over is given up (the loop takes
commands every tick; only an E-stop pressed in the same tick drops a start)."""


class StartRefused(RunRefused):
    """A start that cannot go ahead; nothing was created. Lists the profile's issues on this
    machine or the plan's violations when those are why."""

    def __init__(
        self,
        message: str,
        *,
        issues: list[Issue] | None = None,
        violations: list[ViolationReport] | None = None,
    ) -> None:
        super().__init__(message)
        self.issues = issues or []
        self.violations = violations or []


class ConsoleUnavailable(RuntimeError):
    """The console cannot do this now (its real-time loop is not running)."""


class ActiveRun(BaseModel):
    """The run in progress, as the console started it."""

    model_config = ConfigDict(frozen=True)

    run_id: int
    profile_id: str
    profile: str
    trainee: str
    started_by: str
    console_watched: bool
    """The watchdog aborts it if the console that started it stops sending heartbeats."""


@dataclass(frozen=True)
class _Started:
    info: ActiveRun
    plan: Plan
    report: PreflightReport


class Console:
    """Everything a console service runs. `open()` starts the threads, `close()` stops them."""

    def __init__(self, config: ServiceConfig) -> None:
        self.config = config
        self.machine = config.machine
        self.store = Store(config.db_path, max_size_bytes=config.db_max_bytes)
        self.loop = MotionProcess(self.machine, time_scale=config.time_scale)
        """The real-time loop and its runner, in a process of their own (`app.motion`)."""
        self.runner = self.loop.runner
        self.recording = Recording(self.store, self.runner)
        self.gstop = GStop(self.runner)
        self.watchdog = Watchdog(self.runner, timeout_s=config.watchdog_s)
        self.catalog = Catalog(self.store, self.machine)
        self.hub = TelemetryHub(self.runner)
        self.view = SceneView(self.machine) if config.view else None
        self.interrupted = self._mark_interrupted()
        """Runs a previous server left open, now marked interrupted."""
        self._start_lock = threading.Lock()
        self._awaited: int | None = None
        self._taken = threading.Event()
        self._last: _Started | None = None
        self.runner.on_event(self._on_event)

    def open(self) -> None:
        self.recording.start()
        self.loop.start()
        self.watchdog.start()
        if self.view is not None:
            self.view.start(lambda: self.runner.latest)

    def close(self) -> None:
        """Abort an active run and give it `shutdown_grace_s` to come to rest; then stop. A run
        still going is recorded as interrupted."""
        try:
            if self.runner.abort("the console is shutting down", by="console"):
                end = time.monotonic() + self.config.shutdown_grace_s
                while self.runner.state == "running" and time.monotonic() < end:
                    time.sleep(0.02)
        except MotionUnavailable:
            pass  # gone or not answering: it aborts by itself once this process has ended
        self.watchdog.stop()
        self.loop.stop()
        if self.view is not None:
            self.view.stop()
        self.recording.close()
        self.store.close()

    # Runs.

    def start_run(
        self, profile_id: str, *, trainee: str, by: str, console_id: str | None
    ) -> tuple[ActiveRun, PreflightReport]:
        """Plan `profile_id` from where the machine is and start it. UnknownProfile, StartRefused
        (409), StoreError (503), ConsoleUnavailable (503); InvalidInput for a bad trainee."""
        profile = self.catalog.profile(profile_id)
        with self._start_lock:
            self._check_can_start()
            try:
                planned = plan(profile, self.machine, start_q=self.runner.position())
            except InvalidInput as exc:
                raise StartRefused(
                    f"{profile.name!r} cannot be flown on {self.machine.name}", issues=exc.issues
                ) from None
            report = preflight(planned)
            if not planned.feasible:
                raise StartRefused(
                    f"{profile.name!r} cannot be flown on {self.machine.name}: "
                    f"{len(report.violations)} violation(s)",
                    violations=list(report.violations),
                )
            self._check_can_start()
            run_id = self.store.create_run(
                trainee, profile_id, profile.to_json(), self.machine, started_by=by
            )
            try:
                self.recording.prepare(run_id)
                self._hand_over(planned, run_id=run_id, trainee=trainee, by=by)
            except (RunRefused, StoreError, InvalidInput) as exc:
                self.recording.discard(run_id, str(exc))
                raise
            if console_id is not None:
                self.watchdog.watch(console_id, run_id)
            info = ActiveRun(
                run_id=run_id,
                profile_id=profile_id,
                profile=profile.name,
                trainee=trainee,
                started_by=by,
                console_watched=console_id is not None,
            )
            self._last = _Started(info=info, plan=planned, report=report)
            return info, report

    def active_run(self) -> ActiveRun | None:
        info, last = self.runner.run_info, self._last
        if info is None or last is None or info.run_id != last.info.run_id:
            return None
        return last.info

    def last_plan(self) -> tuple[ActiveRun, Plan, PreflightReport] | None:
        """The plan of the run started last (active or not)."""
        last = self._last
        return None if last is None else (last.info, last.plan, last.report)

    def _check_can_start(self) -> None:
        if not self.loop.running:
            raise ConsoleUnavailable("the real-time loop is not running; restart the console")
        state = self.runner.state
        if state != "idle":
            what = "a run is active" if state == "running" else f"the machine is in {state}"
            raise StartRefused(f"a run can only start when the machine is idle; {what}")
        refusal = self.gstop.refusal()
        if refusal:
            raise StartRefused(refusal)
        if not self.store.writable:
            raise StoreError(f"runs cannot be recorded: {self.store.read_only_reason}")

    def _hand_over(self, planned: Plan, *, run_id: int, trainee: str, by: str) -> None:
        """Give the runner the plan and wait until its loop has started it."""
        self._taken.clear()
        self._awaited = run_id
        try:
            self.runner.start(planned, run_id=run_id, trainee=trainee, by=by)
            if not self._taken.wait(START_TIMEOUT_S):
                raise StartRefused(
                    f"the loop did not start the run (the machine is {self.runner.state})"
                )
        finally:
            self._awaited = None

    def _on_event(self, event: RunEvent) -> None:
        # Receiving thread: only flags.
        if event.kind == "started" and event.run_id == self._awaited:
            self._taken.set()

    def _mark_interrupted(self) -> list[int]:
        if not self.store.writable:
            self.runner.set_alarm(
                ALARM_KEY, f"the run database is read-only: {self.store.read_only_reason}"
            )
            return []
        ids = self.store.mark_interrupted()
        if ids:
            log.warning("runs %s were left open by a previous server: marked interrupted", ids)
        return ids
