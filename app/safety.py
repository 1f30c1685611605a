"""Safety inputs beside the instructor's buttons: the pilot's G-stop and the console watchdog.

- G-stop: a grip the pilot holds during a run. Releasing it while a run is active aborts the run
  ("pilot released the G-stop", by "pilot"). While the grip reports released, no run starts. A
  console without a grip never reports it (state unknown) and runs start as usual.
- Watchdog: a run started from a console (a console id) is aborted when that console has sent no
  heartbeat for longer than `timeout_s` ("console heartbeat lost", by "watchdog"): the instructor
  who could abort it is no longer connected. It checks on its own thread, so it fires however busy
  or stuck the web server is. A run started without a console id is not watched.

Both only call the runner's `abort`, which is never refused; the abort reason ends up in the run
record.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from pydantic import BaseModel, ConfigDict

from app.motion import RemoteRunner
from app.runner import RunEvent
from app.store import utc_now

GSTOP_REASON = "pilot released the G-stop"
HEARTBEAT_REASON = "console heartbeat lost"
CONSOLE_ID_PATTERN = r"^[A-Za-z0-9._:-]{1,100}$"
"""A console id: the dashboard makes one per browser tab (e.g. a random UUID)."""


class GStopStatus(BaseModel):
    model_config = ConfigDict(frozen=True)

    pressed: bool | None
    """None until the grip reports for the first time."""
    changed_at: str | None
    """Wall-clock time (ISO 8601 UTC) of the last change."""


class GStop:
    """The pilot's G-stop (a dead man's grip): its state and the abort on release."""

    def __init__(self, runner: RemoteRunner) -> None:
        self._runner = runner
        self._lock = threading.Lock()
        self._status = GStopStatus(pressed=None, changed_at=None)

    def report(self, pressed: bool) -> bool:
        """The grip's state now; True when this release aborted the run."""
        with self._lock:
            if pressed != self._status.pressed:
                self._status = GStopStatus(pressed=pressed, changed_at=utc_now())
        if pressed:
            return False
        return self._runner.abort(GSTOP_REASON, by="pilot")

    def status(self) -> GStopStatus:
        return self._status

    def refusal(self) -> str | None:
        """Why a run may not start now, or None."""
        if self._status.pressed is False:
            return "the pilot's G-stop is released: the pilot must hold it before a run starts"
        return None


class WatchdogStatus(BaseModel):
    model_config = ConfigDict(frozen=True)

    timeout_s: float
    watching: bool
    """A run from a console is active and watched."""
    heartbeat_age_s: float | None
    """Seconds since the watched console's last heartbeat."""


class Watchdog:
    """Aborts the run when its console stops sending heartbeats for `timeout_s` (wall clock)."""

    def __init__(
        self,
        runner: RemoteRunner,
        *,
        timeout_s: float,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not timeout_s > 0:
            raise ValueError(f"timeout_s = {timeout_s!r}: must be > 0")
        self._runner = runner
        self.timeout_s = timeout_s
        self._clock = clock
        self._lock = threading.Lock()
        self._console: str | None = None
        self._run_id: int | None = None
        self._last_beat = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        runner.on_event(self._on_event)

    def watch(self, console_id: str, run_id: int) -> None:
        """Watch the run `run_id` started from `console_id`; the start counts as a heartbeat."""
        with self._lock:
            self._console, self._run_id, self._last_beat = console_id, run_id, self._clock()

    def beat(self, console_id: str) -> bool:
        """A heartbeat from a console; True when it is the one being watched."""
        with self._lock:
            if console_id != self._console:
                return False
            self._last_beat = self._clock()
            return True

    def status(self) -> WatchdogStatus:
        with self._lock:
            watching = self._console is not None
            age = self._clock() - self._last_beat if watching else None
        return WatchdogStatus(timeout_s=self.timeout_s, watching=watching, heartbeat_age_s=age)

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="watchdog", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def _on_event(self, event: RunEvent) -> None:
        # Receiving thread: a run that ended is no longer watched. Attribute writes, no waiting.
        if event.kind == "ended" and event.run_id == self._run_id:
            self._console = self._run_id = None

    def _run(self) -> None:
        period = min(0.05, self.timeout_s / 10)
        while not self._stop.wait(period):
            with self._lock:
                late = self._console is not None and (
                    self._clock() - self._last_beat > self.timeout_s
                )
                if late:
                    self._console = self._run_id = None
            if late:
                self._runner.abort(HEARTBEAT_REASON, by="watchdog")
