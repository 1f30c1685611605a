"""Runs into the store: every frame of a run to its recorder, its outcome to its record.

The console creates the run record and its `Recorder` before the run starts (`prepare`). Then:
- in the thread that receives the motion process's frames, the runner's "started" event makes
  that recorder the active one and its "ended" event clears it, so exactly the run's frames (from
  its first tick to the tick the arm is at rest) reach `Recorder.append`, which is O(1) and never
  blocks. The event listener otherwise only enqueues the event;
- a worker thread takes the events from the queue and does every store call: on "ended" it
  closes the recorder and stores the outcome with who stopped the run and why (the "aborted",
  "estopped" or "faulted" event that matches the outcome); between events it turns a recorder's
  write error (disk full, read-only) into the runner alarm `ALARM_KEY`, which never stops a run
  or an abort.
"""

from __future__ import annotations

import logging
import queue
import threading

from pydantic import BaseModel, ConfigDict

from app.motion import RemoteRunner
from app.runner import RunEvent
from app.store import Outcome, Recorder, Store, StoreError
from core.errors import InvalidInput

log = logging.getLogger(__name__)

ALARM_KEY = "storage"
STOP_EVENTS = ("aborted", "estopped", "faulted")
"""Events that say who stopped a run and why, each named like the outcome it leads to."""
CHECK_INTERVAL_S = 0.25


class RecordingStatus(BaseModel):
    """How the recording of the active run goes."""

    model_config = ConfigDict(frozen=True)

    run_id: int
    frames_written: int
    frames_lost: int
    error: str | None


class Recording:
    """Wires a runner to a store. `start()` the worker, `close()` at shut-down."""

    def __init__(self, store: Store, runner: RemoteRunner) -> None:
        self._store = store
        self._runner = runner
        self._recorders: dict[int, Recorder] = {}
        """Open recorders by run id: added by `prepare`, removed when their run is closed."""
        self._active: Recorder | None = None
        """The recorder of the run the loop is playing (rebound in the receiving thread only)."""
        self._events: queue.SimpleQueue[RunEvent | None] = queue.SimpleQueue()
        self._stops: dict[int, dict[str, RunEvent]] = {}
        self._thread = threading.Thread(target=self._work, name="run-recording", daemon=True)
        runner.add_sink(self._sink)
        runner.on_event(self._on_event)

    def start(self) -> None:
        self._thread.start()

    def prepare(self, run_id: int) -> None:
        """Open the recorder of a created run; its frames are taken from its "started" on."""
        self._recorders[run_id] = self._store.recorder(run_id)

    def discard(self, run_id: int, reason: str) -> None:
        """Close a prepared run that never started (the runner refused it); nothing is recorded
        and the record says why."""
        recorder = self._recorders.pop(run_id, None)
        if recorder is not None:
            recorder.close()
        try:
            self._store.finish_run(
                run_id, "aborted", aborted_by="console", abort_reason=f"not started: {reason}"
            )
        except StoreError:
            log.exception(
                "run %s never started and cannot be closed; the next start-up marks it interrupted",
                run_id,
            )

    def status(self) -> RecordingStatus | None:
        recorder = self._active
        if recorder is None:
            return None
        s = recorder.status()
        return RecordingStatus(
            run_id=recorder.run_id,
            frames_written=s.frames_written,
            frames_lost=s.frames_lost,
            error=s.error,
        )

    def close(self) -> None:
        """Finish the queued events, then close any run still open as interrupted (the console
        stopped during it)."""
        self._events.put(None)
        if self._thread.is_alive():
            self._thread.join(timeout=15.0)
        self._active = None
        for run_id in list(self._recorders):
            self._close_run(
                run_id,
                "interrupted",
                by="console",
                reason="the console stopped during the run",
            )

    # The thread that receives frames and events (`MotionProcess`): nothing here may wait.

    def _sink(self, frame) -> None:
        recorder = self._active
        if recorder is not None:
            recorder.append(frame)

    def _on_event(self, event: RunEvent) -> None:
        if event.kind == "started" and event.run_id is not None:
            self._active = self._recorders.get(event.run_id)
        elif event.kind == "ended":
            self._active = None
        self._events.put(event)

    # Worker thread.

    def _work(self) -> None:
        while True:
            try:
                event = self._events.get(timeout=CHECK_INTERVAL_S)
            except queue.Empty:
                self._check_writes()
                continue
            if event is None:
                return
            try:
                self._handle(event)
            except Exception:  # the worker must outlive any one event
                log.exception("recording %s failed", event)

    def _handle(self, event: RunEvent) -> None:
        run_id = event.run_id
        if run_id is None or run_id not in self._recorders:
            return
        if event.kind in STOP_EVENTS:
            self._stops.setdefault(run_id, {}).setdefault(event.kind, event)
        elif event.kind == "ended":
            outcome: Outcome = event.outcome or "completed"
            stop = self._stops.pop(run_id, {}).get(outcome)
            by, reason = (stop.by, stop.reason) if stop else (None, None)
            self._close_run(run_id, outcome, by=by, reason=reason)

    def _check_writes(self) -> None:
        recorder = self._active
        if recorder is None:
            return
        error = recorder.error
        text = None if error is None else f"run {recorder.run_id}: telemetry not stored: {error}"
        self._runner.set_alarm(ALARM_KEY, text)

    def _close_run(
        self, run_id: int, outcome: Outcome, *, by: str | None, reason: str | None
    ) -> None:
        recorder = self._recorders.pop(run_id)
        status = recorder.close()
        try:
            self._store.finish_run(run_id, outcome, aborted_by=by, abort_reason=reason)
        except (StoreError, InvalidInput) as exc:
            self._runner.set_alarm(
                ALARM_KEY,
                f"run {run_id} ({outcome}) could not be closed in the database: {exc}; it is "
                "marked interrupted at the next start",
            )
            return
        lost = status.frames_lost
        self._runner.set_alarm(
            ALARM_KEY,
            f"run {run_id}: {lost} telemetry frame(s) were not stored" if lost else None,
        )
