"""The motion process's side: the runner, its loop, and the two threads that talk to the console.

Threads: the loop (`RealtimeLoop`, SCHED_FIFO where allowed), the sender (ships the outbox every
`SEND_INTERVAL_S`), and the main thread answering the console's calls. Nothing the console does
can make the loop wait: its sink and listener only append to the outbox.
"""

from __future__ import annotations

import gc
import logging
import signal
import threading
import time
from collections import deque
from multiprocessing.connection import Connection

from app.motion._wire import (
    CALLS,
    CONSOLE_SILENCE_S,
    SEND_INTERVAL_S,
    Call,
    LogRecord,
    Reply,
    Setup,
)
from app.realtime import HELPER_PRIORITY, RealtimeLoop, ask_realtime
from app.runner import REST_RAD_S, Runner, RunRefused
from app.telemetry import Frame

log = logging.getLogger("app.motion")

MAX_PENDING_FRAMES = 2000
"""Frames kept for a console that stopped reading (10 s); newer ones are dropped, not queued."""

WATCH_S = 0.1
"""How often the command thread looks at the loop and the console's silence between calls."""

REST_WAIT_S = 600.0
"""How long a motion process whose console is gone waits for the arm to come to rest."""


class _Outbox:
    """Frames, events and log records on their way to the console, in the order they happened.
    One producer appends (the loop, or a logging thread), one consumer takes (the sender)."""

    def __init__(self) -> None:
        self._items: deque[object] = deque()
        self.dropped = 0

    def frame(self, frame: Frame) -> None:
        if len(self._items) >= MAX_PENDING_FRAMES:
            self.dropped += 1
            return
        self._items.append(frame)

    def put(self, item: object) -> None:
        """An event or a log record: never dropped (they are few)."""
        self._items.append(item)

    def take(self) -> list[object]:
        items = []
        while self._items:
            items.append(self._items.popleft())
        return items


class _ToConsole(logging.Handler):
    """Log records go to the console, which logs them where its own go."""

    def __init__(self, outbox: _Outbox) -> None:
        super().__init__()
        self._outbox = outbox

    def emit(self, record: logging.LogRecord) -> None:
        self._outbox.put(LogRecord(record.levelno, self.format(record)))


class Host:
    """A runner ticked by a real-time loop, serving one console."""

    def __init__(self, setup: Setup, stream: Connection) -> None:
        self.runner = Runner(setup.machine)
        for key, text in setup.alarms.items():
            self.runner.set_alarm(key, text)
        self.loop = RealtimeLoop(self.runner, time_scale=setup.time_scale)
        self.outbox = _Outbox()
        self.runner.add_sink(self.outbox.frame)
        self.runner.on_event(self.outbox.put)
        self._stream: Connection | None = stream
        self._stopping = threading.Event()
        self._sender = threading.Thread(target=self._send, name="motion-sender", daemon=True)

    def serve(self, control: Connection) -> int:
        """Answer calls until the console says stop or is gone (0), or the loop has died (1)."""
        self.loop.start()
        self._sender.start()
        try:
            control.send(Reply(0, "ok", "ready"))
            heard, silent = time.monotonic(), False
            while self.loop.running:
                if not control.poll(WATCH_S):
                    if not silent and time.monotonic() - heard >= CONSOLE_SILENCE_S:
                        self._abort(f"the console did not call for {CONSOLE_SILENCE_S:g} s")
                        silent = True
                    continue
                heard, silent = time.monotonic(), False
                call: Call = control.recv()
                control.send(self._answer(call))
                if call.name == "stop":
                    return 0
            log.error("the real-time loop has stopped: the motion process ends")
            return 1
        except (EOFError, OSError):
            self._abort("the console's process ended")
            self._wait_for_rest()
            return 0
        finally:
            self.loop.stop()
            self._stopping.set()
            self._sender.join(1.0)
            self.runner.close()

    def _answer(self, call: Call) -> Reply:
        if call.name not in CALLS:
            return Reply(call.id, "error", f"the motion process has no call {call.name!r}")
        try:
            if call.name == "timing":
                value: object = self.loop.timing()
            elif call.name in ("ping", "stop"):
                value = None
            else:
                target = getattr(self.runner, call.name)
                value = target(*call.args, **(call.kwargs or {})) if callable(target) else target
        except RunRefused as exc:
            return Reply(call.id, "refused", str(exc))
        except Exception as exc:  # the console gets the failure; the loop goes on
            log.exception("the motion process failed on %s", call.name)
            return Reply(call.id, "error", f"{type(exc).__name__}: {exc}")
        return Reply(call.id, "ok", value)

    def _abort(self, reason: str) -> None:
        if self.runner.abort(reason, by="motion process"):
            log.warning("run aborted: %s", reason)

    def _wait_for_rest(self) -> None:
        end = time.monotonic() + REST_WAIT_S
        while time.monotonic() < end:
            frame = self.runner.latest
            if self.runner.state != "running" and (frame is None or abs(frame.dq[0]) <= REST_RAD_S):
                return
            time.sleep(0.05)

    def _send(self) -> None:
        reported = 0
        while not self._stopping.wait(SEND_INTERVAL_S):
            if self.outbox.dropped > reported:
                log.warning(
                    "the console reads too slowly: %d frames dropped so far",
                    self.outbox.dropped,
                )
                reported = self.outbox.dropped
            self._ship()
        self._ship()

    def _ship(self) -> None:
        items = self.outbox.take()
        if not items or self._stream is None:
            return
        try:
            self._stream.send(items)
        except OSError:  # the console is gone: the loop brakes on without it
            self._stream = None


def main(argv: list[str]) -> int:
    """Serve the console on the inherited connections CONTROL_FD and STREAM_FD."""
    # Ctrl-C in a terminal and a service manager's SIGTERM reach the whole process group: the
    # console then brings the run to rest and stops this process; dying first would drop the arm.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    control = Connection(int(argv[0]))
    stream = Connection(int(argv[1]), readable=False)
    setup: Setup = control.recv()
    host = Host(setup, stream)
    handler = _ToConsole(host.outbox)
    logging.basicConfig(level=logging.INFO, handlers=[handler], format="%(message)s")
    if setup.time_scale <= 1.0:  # a loop at the wall clock's pace; a faster one is a simulation
        # Before any thread starts: they all inherit it (the loop then raises its own).
        ask_realtime(HELPER_PRIORITY, who="the motion process's command and sender threads")
    # What exists now lives as long as the process. Frozen, it is left out of the loop's full
    # collections, which would otherwise traverse these 36,000 objects for 8-11 ms: missed ticks.
    gc.collect()
    gc.freeze()
    return host.serve(control)
