"""The console's side: start and stop the motion process, call it, and republish what it sends."""

from __future__ import annotations

import contextlib
import itertools
import logging
import os
import socket
import subprocess
import sys
import threading
import time
from dataclasses import replace
from multiprocessing.connection import Connection

from app.fanout import FrameSource
from app.motion._wire import PING_INTERVAL_S, Call, LogRecord, Reply, Setup
from app.realtime import LoopTiming, check_time_scale
from app.runner import RunEvent, RunInfo, RunRefused
from app.telemetry import Frame, RunState
from core.machine import Machine
from core.planner import Plan

log = logging.getLogger("app.motion")

CALL_TIMEOUT_S = 2.0
"""A call not answered in this time fails (the motion process is stuck or gone)."""

START_TIMEOUT_S = 30.0
STOP_TIMEOUT_S = 5.0


class MotionUnavailable(RuntimeError):
    """The motion process is not running or does not answer; the command was not carried out."""


class _Link:
    """Calls over the control connection, one at a time, each matched to its reply."""

    def __init__(self, conn: Connection) -> None:
        self._conn = conn
        self._lock = threading.Lock()
        self._ids = itertools.count(1)
        self.lost: str | None = None
        """Why the motion process can no longer be called, once it cannot."""

    def call(self, name: str, *args: object, **kwargs: object) -> object:
        with self._lock:
            if self.lost is not None:
                raise MotionUnavailable(self.lost)
            call_id = next(self._ids)
            try:
                self._conn.send(Call(call_id, name, args, kwargs))
                reply = self._reply_to(call_id, name)
            except (EOFError, OSError) as exc:
                self.lose(f"the motion process is gone ({type(exc).__name__})")
                raise MotionUnavailable(self.lost) from None
        if reply.outcome == "refused":
            raise RunRefused(str(reply.value))
        if reply.outcome == "error":
            raise RuntimeError(f"the motion process failed on {name}: {reply.value}")
        return reply.value

    def _reply_to(self, call_id: int, name: str) -> Reply:
        deadline = time.monotonic() + CALL_TIMEOUT_S
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not self._conn.poll(remaining):
                late = f"the motion process did not answer {name} within {CALL_TIMEOUT_S:g} s"
                log.warning("%s", late)
                raise MotionUnavailable(late)
            reply: Reply = self._conn.recv()
            if reply.id == call_id:  # an older one answers a call that was given up on
                return reply

    def lose(self, reason: str) -> None:
        if self.lost is None:
            self.lost = reason

    def close(self) -> None:
        self._conn.close()


class RemoteRunner(FrameSource):
    """The runner in the motion process, as the console's consumers and API see it: the same
    commands and readings as `Runner`, and its frames and events republished here."""

    def __init__(self, machine: Machine) -> None:
        super().__init__()
        self.machine = machine
        self.dt = machine.interpolation_period_s
        self._link: _Link | None = None
        self._alarms: dict[str, str] = {}

    def _call(self, name: str, *args: object, **kwargs: object) -> object:
        link = self._link
        if link is None:
            raise MotionUnavailable("the motion process is not running")
        return link.call(name, *args, **kwargs)

    @property
    def gone(self) -> bool:
        """The motion process is not running (never started, stopped, or ended)."""
        link = self._link
        return link is None or link.lost is not None

    @property
    def state(self) -> RunState:
        """`fault` once the motion process is gone: nothing can be commanded. One that is there but
        slow to answer raises MotionUnavailable: its run may well go on."""
        return "fault" if self.gone else self._call("state")  # type: ignore[return-value]

    @property
    def run_info(self) -> RunInfo | None:
        return None if self.gone else self._call("run_info")  # type: ignore[return-value]

    def position(self) -> tuple[float, ...]:
        """The drives' actual joint positions, rad."""
        return self._call("position")  # type: ignore[return-value]

    def start(
        self, plan: Plan, *, run_id: int | None = None, trainee: str = "", by: str = "instructor"
    ) -> None:
        self._call("start", plan, run_id=run_id, trainee=trainee, by=by)

    def hold(self, *, by: str = "instructor") -> None:
        self._call("hold", by=by)

    def resume(self, *, by: str = "instructor") -> None:
        self._call("resume", by=by)

    def abort(self, reason: str, *, by: str) -> bool:
        return bool(self._call("abort", reason, by=by))

    def estop(self, *, by: str, reason: str = "emergency stop") -> None:
        self._call("estop", by=by, reason=reason)

    def reset(self, *, by: str = "instructor") -> None:
        self._call("reset", by=by)

    def set_alarm(self, key: str, text: str | None) -> None:
        """Kept here too, so that a motion process started later shows it from its first frame."""
        if text is None:
            self._alarms.pop(key, None)
        else:
            self._alarms[key] = text
        if self._link is not None:
            with contextlib.suppress(MotionUnavailable):  # nothing to show it; health says why
                self._call("set_alarm", key, text)

    def alarms(self) -> dict[str, str]:
        return dict(self._alarms)

    def _attach(self, link: _Link | None) -> None:
        self._link = link


class MotionProcess:
    """Starts, watches and stops the motion process; in the console it stands where the
    `RealtimeLoop` would (start, stop, running, timing) and `runner` where the `Runner` would."""

    def __init__(self, machine: Machine, *, time_scale: float = 1.0) -> None:
        check_time_scale(time_scale)  # here, not only in the motion process: before it starts
        self.runner = RemoteRunner(machine)
        self.time_scale = time_scale
        self._process: subprocess.Popen | None = None
        self._link: _Link | None = None
        self._threads: list[threading.Thread] = []
        self._last_timing = LoopTiming(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, "not started")

    @property
    def pid(self) -> int | None:
        """The motion process's id (for `chrt -p`, `top`), while it runs."""
        return None if self._process is None else self._process.pid

    @property
    def running(self) -> bool:
        return self._process is not None and self._process.poll() is None and not self.runner.gone

    def start(self) -> None:
        """Start the motion process and wait until its loop has started. MotionUnavailable if
        it does not."""
        if self._process is not None:
            return
        control, control_theirs = socket.socketpair()
        stream, stream_theirs = socket.socketpair()
        fds = (control_theirs.fileno(), stream_theirs.fileno())
        env = {k: v for k, v in os.environ.items() if not k.endswith("_TOKEN")}  # not its business
        self._process = subprocess.Popen(
            [sys.executable, "-m", "app.motion", *map(str, fds)],
            pass_fds=fds,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            env=env,
        )
        control_theirs.close()
        stream_theirs.close()
        conn = Connection(control.detach())
        try:
            conn.send(Setup(self.runner.machine, self.time_scale, self.runner.alarms()))
            if not conn.poll(START_TIMEOUT_S):
                raise EOFError
            conn.recv()
        except (EOFError, OSError):
            stream.close()
            self._process.kill()
            why = self._process.communicate(timeout=STOP_TIMEOUT_S)[1].decode(errors="replace")
            self._process = None
            raise MotionUnavailable(f"the motion process did not start: {why.strip()}") from None
        self._link = _Link(conn)
        self.runner._attach(self._link)
        self._threads = [
            threading.Thread(target=target, args=args, name=name, daemon=True)
            for target, args, name in (
                (self._receive, (Connection(stream.detach(), writable=False),), "motion-receive"),
                (self._ping, (), "motion-ping"),
                (self._log_stderr, (), "motion-stderr"),
            )
        ]
        for thread in self._threads:
            thread.start()

    def stop(self) -> None:
        """Stop the motion process (the console has brought the run to rest, or given up)."""
        process, link = self._process, self._link
        if process is None or link is None:
            return
        with contextlib.suppress(MotionUnavailable):  # gone already
            link.call("stop")
        link.lose("the motion process was stopped")
        try:
            process.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            log.error("the motion process did not stop in %g s: killed", STOP_TIMEOUT_S)
            process.kill()
            process.wait()
        for thread in self._threads:
            thread.join(STOP_TIMEOUT_S)
        link.close()
        self.runner._attach(None)
        self._process = self._link = None
        self._threads = []

    def timing(self) -> LoopTiming:
        """The loop's timing; while the motion process cannot answer, the last figures and why."""
        try:
            timing = self.runner._call("timing")
        except MotionUnavailable as exc:
            return replace(self._last_timing, scheduling=f"not running: {exc}")
        assert isinstance(timing, LoopTiming)
        self._last_timing = timing
        return timing

    # Threads.

    def _receive(self, stream: Connection) -> None:
        """Frames and events, republished in the order the loop made them; log records logged."""
        runner = self.runner
        try:
            while True:
                for item in stream.recv():
                    if isinstance(item, Frame):
                        runner._publish(item)
                    elif isinstance(item, RunEvent):
                        runner._tell(item)
                    elif isinstance(item, LogRecord):
                        log.log(item.level, "%s", item.message)
        except (EOFError, OSError):
            pass
        finally:
            stream.close()
        if self._link is not None and self._link.lost is None:
            code = self._exit_code()
            self._link.lose(f"the motion process ended (exit code {code})")
            log.error("the motion process ended (exit code %s): the machine cannot move", code)

    def _exit_code(self) -> int | None:
        """The motion process's exit code once it has ended (None if it has not, after 1 s)."""
        try:
            return None if self._process is None else self._process.wait(1.0)
        except subprocess.TimeoutExpired:
            return None

    def _ping(self) -> None:
        link = self._link
        while link is not None and link.lost is None:
            time.sleep(PING_INTERVAL_S)
            try:
                link.call("ping")
            except (MotionUnavailable, RuntimeError):
                continue

    def _log_stderr(self) -> None:
        process = self._process
        if process is None or process.stderr is None:
            return
        for line in process.stderr:
            log.error("motion process: %s", line.decode(errors="replace").rstrip())
