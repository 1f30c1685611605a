"""The real-time loop: a dedicated thread that ticks the runner every 5 ms on absolute deadlines.

Deadlines are start + k * period / time_scale on the monotonic high-resolution clock, never "now +
period", so lateness does not accumulate; simulated time always advances one interpolation period
per tick (a time scale of 10 runs ten ticks per 5 ms of wall time). A tick that ends after the next
deadline is an overrun; the loop then runs the next tick at once to catch up.

Python threads share one interpreter lock. The loop sleeps until about half a millisecond before
its deadline and spins the rest, and the interpreter's switch interval is lowered to 0.5 ms, so
another thread holding the lock delays a tick by at most about that.

The operating system must also run the loop thread when it wakes. On a host whose cores are busy
(the web server's own threads, browsers, other programs) a normal thread waits its turn for
milliseconds, so a loop at the wall clock's pace asks for real-time scheduling (SCHED_FIFO at
`RT_PRIORITY`): allowed for root, with CAP_SYS_NICE, or with an RLIMIT_RTPRIO of at least
`RT_PRIORITY` (`docker run --ulimit rtprio=10`, systemd's `LimitRTPRIO=10`). Where it is not
allowed the loop runs as a normal thread and `LoopTiming.scheduling` says why. A faster-than-real
loop (a simulation) never asks: it spins most of its time and at real-time priority would starve
the rest of the host.

Python's cyclic garbage collector runs in whichever thread allocates when its counts are due, and
holds the interpreter lock while it works: 1 to 5 ms measured in the web server's thread under 50
clients, long enough to make the loop miss a tick. So while a loop runs it owns the collector
(`_Collector`): automatic collection is off and the loop collects right after a tick, in the slack
before the next deadline, with the interpreter's own thresholds, and a full collection at most
every `FULL_COLLECTION_S`.
"""

from __future__ import annotations

import gc
import logging
import os
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from app.runner import Runner

log = logging.getLogger(__name__)

SPIN_S = 0.0005
"""The loop sleeps until this long before a deadline, then spins: sleep wakes up late by ~0.1 ms."""

SWITCH_INTERVAL_S = 0.0005

RT_PRIORITY = 10
"""SCHED_FIFO priority of the loop thread: above every normal thread, below the kernel's interrupt
threads (50), which must still preempt it."""

HELPER_PRIORITY = 5
"""SCHED_FIFO priority of the other threads of the loop's process (`app.motion`). A normal thread
that holds the interpreter lock can be descheduled for a time slice (3-4 ms, measured) while the
loop waits for the lock; at real-time priority nothing but the loop preempts it."""

FULL_COLLECTION_S = 30.0
"""Wall time between the loop's full collections (well under a millisecond in the motion process,
whose start-up objects are frozen, `gc.freeze()`); younger generations are collected as often as
the interpreter would."""

WINDOW = 12_000
"""Ticks kept for the statistics: one minute at 200 Hz."""


@dataclass(frozen=True)
class LoopTiming:
    """How well the loop keeps time, over the last `WINDOW` ticks. Times in milliseconds."""

    ticks: int
    lateness_p50_ms: float
    lateness_p99_ms: float
    lateness_max_ms: float
    compute_p50_ms: float
    compute_p99_ms: float
    compute_max_ms: float
    overruns: int
    """Ticks, since the start, that ended after the next deadline."""
    scheduling: str
    """How the operating system schedules the loop thread: "SCHED_FIFO 10", or "normal" and why."""


def check_time_scale(time_scale: float) -> None:
    """ValueError unless `time_scale` (simulated seconds per wall second) is a positive number."""
    if not (time_scale > 0 and np.isfinite(time_scale)):
        raise ValueError(f"time_scale = {time_scale!r}: must be a positive number")


class RealtimeLoop:
    """Ticks a runner on its own thread. `time_scale` > 1 runs faster than the wall clock."""

    def __init__(self, runner: Runner, *, time_scale: float = 1.0) -> None:
        check_time_scale(time_scale)
        self.runner = runner
        self.period = runner.dt / time_scale
        self._lateness = np.zeros(WINDOW)
        self._compute = np.zeros(WINDOW)
        self._ticks = 0
        self._overruns = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._previous_switch = sys.getswitchinterval()
        self._scheduling = "normal (not started)"

    def start(self) -> None:
        if self._thread is not None:
            return
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        self._thread = threading.Thread(target=self._run, name="realtime-loop", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        sys.setswitchinterval(self._previous_switch)

    @property
    def native_id(self) -> int | None:
        """The operating system's id of the loop thread (for `chrt -p`, `top -H`), if running."""
        return None if self._thread is None else self._thread.native_id

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def timing(self) -> LoopTiming:
        n = min(self._ticks, WINDOW)
        late = self._lateness[:n] * 1e3
        compute = self._compute[:n] * 1e3

        def p50_p99_max(values: np.ndarray) -> list[float]:
            # One sort for all three: this runs for every status poll, beside the loop.
            return [float(v) for v in np.percentile(values, [50, 99, 100])] if n else [0.0] * 3

        late_p50, late_p99, late_max = p50_p99_max(late)
        compute_p50, compute_p99, compute_max = p50_p99_max(compute)
        return LoopTiming(
            ticks=self._ticks,
            lateness_p50_ms=late_p50,
            lateness_p99_ms=late_p99,
            lateness_max_ms=late_max,
            compute_p50_ms=compute_p50,
            compute_p99_ms=compute_p99,
            compute_max_ms=compute_max,
            overruns=self._overruns,
            scheduling=self._scheduling,
        )

    def _run(self) -> None:
        self._scheduling = (
            ask_realtime(RT_PRIORITY, who="the real-time loop")
            if self.period >= self.runner.dt
            else "normal (faster than real time: a simulation)"
        )
        collector = _Collector.take_over()
        try:
            self._tick_until_stopped(collector)
        finally:
            if collector is not None:
                collector.hand_back()

    def _tick_until_stopped(self, collector: _Collector | None) -> None:
        clock = time.perf_counter
        deadline = clock() + self.period
        while not self._stop.is_set():
            remaining = deadline - clock()
            if remaining > SPIN_S:
                time.sleep(remaining - SPIN_S)
            while clock() < deadline:
                pass
            woke = clock()
            self.runner.step()
            done = clock()
            slot = self._ticks % WINDOW
            self._lateness[slot] = woke - deadline
            self._compute[slot] = done - woke
            self._ticks += 1
            deadline += self.period
            if done > deadline:
                self._overruns += 1
            elif collector is not None:
                collector.collect_if_due()


def ask_realtime(priority: int, *, who: str) -> str:
    """Make the calling thread SCHED_FIFO at `priority` if the system allows it (threads it starts
    then inherit it); say what it is, and log a refusal as what `who` runs as."""
    if not hasattr(os, "sched_setscheduler"):
        return "normal (this system has no SCHED_FIFO)"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        scheduling = (
            f"normal (SCHED_FIFO {priority} refused: {exc.strerror}; needs root, CAP_SYS_NICE "
            f"or an rtprio limit of at least {priority})"
        )
        log.warning("%s runs as a %s", who, scheduling)
        return scheduling
    return f"SCHED_FIFO {priority}"


class _Collector:
    """The cyclic garbage collector, run by the loop thread between ticks, not automatically."""

    def __init__(self) -> None:
        self._thresholds = gc.get_threshold()
        self._last_full = time.monotonic()

    @classmethod
    def take_over(cls) -> _Collector | None:
        """Turn automatic collection off; None if it already was (another loop owns it, or the
        program chose so), and then this loop leaves the collector alone."""
        if not gc.isenabled():
            return None
        gc.disable()
        return cls()

    def hand_back(self) -> None:
        gc.enable()

    def collect_if_due(self) -> None:
        """Collect the oldest generation whose count passed its threshold, as the interpreter
        would; the oldest one only every FULL_COLLECTION_S."""
        young, middle, old = gc.get_count()
        first, second, third = self._thresholds
        if young < first:
            return
        generation = 0
        if middle >= second:
            generation = 1
            now = time.monotonic()
            if old >= third and now - self._last_full >= FULL_COLLECTION_S:
                generation = 2
                self._last_full = now
        gc.collect(generation)
