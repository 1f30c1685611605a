"""3D view speed: time per publish batch, the update rate reached, and what it costs a 5 ms loop.

Run: python benchmarks/bench_scene.py   (prints numbers; nothing is asserted)

1. Batch: `SceneView.show` of a new pose (every link node, the arrow, its colour and the label in
   one `server.atomic()` batch) and a live `publish` (the same plus the head trail), with one
   WebSocket client connected and reading, as a browser would.
2. Rate: the publisher thread at 30 and 60 Hz fed by a 200 Hz fake loop for 3 s: batches sent by
   the view and batches the client received, per second.
3. Loop: lateness of a 5 ms sleep-until loop thread (like the runner's) alone, then with the
   publisher at 60 Hz and the client; p50/p99/max in ms.
"""

from __future__ import annotations

import math
import platform
import threading
import time

import numpy as np
import viser
from websockets.sync.client import connect

from app.scene import SceneView
from app.telemetry import Frame
from core import kinematics as kin
from core.machine import Machine, load_machine

PERIOD = 0.005


class Reader:
    """A client reading every message the view sends, like one browser tab."""

    def __init__(self, port: int) -> None:
        self.received = 0
        self._ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"])
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        try:
            for _ in self._ws:
                self.received += 1
        except Exception:
            return

    def close(self) -> None:
        self._ws.close()
        self._thread.join(timeout=2.0)


def frame(machine: Machine, seq: int) -> Frame:
    t = seq * PERIOD
    q = tuple(
        0.8 * math.sin(0.7 * t * (j + 1)) + (3.0 * t if j == 0 else 0.0)
        for j in range(machine.n_axes)
    )
    dq = (3.0,) + (0.0,) * (machine.n_axes - 1)
    zeros = (0.0,) * machine.n_axes
    s = kin.felt_state(machine, q, dq, zeros)
    return Frame(
        seq,
        t,
        "running",
        "profile",
        0,
        3.0,
        s.g,
        s.gx,
        s.gy,
        s.gz,
        q,
        q,
        dq,
        zeros,
        (s.wx, s.wy, s.wz),
        (s.cx, s.cy, s.cz),
    )


def percentiles(samples: list[float]) -> str:
    a = np.array(samples) * 1e3
    return (
        f"mean {a.mean():.3f}, p50 {np.median(a):.3f}, p99 {np.percentile(a, 99):.3f}, "
        f"max {a.max():.3f} ms"
    )


def bench_batches(machine: Machine) -> None:
    with SceneView(machine) as view:
        reader = Reader(view.port)
        time.sleep(0.5)
        frames = [frame(machine, i) for i in range(2000)]
        shows = []
        for f in frames:
            start = time.perf_counter()
            view.show(f.q, (f.gx, f.gy, f.gz), f"{f.g:.2f} G")
            shows.append(time.perf_counter() - start)
        publishes = []
        for f in frames:
            start = time.perf_counter()
            view.publish(f)
            publishes.append(time.perf_counter() - start)
        reader.close()
    print(f"{machine.kind} show batch:    {percentiles(shows[100:])}")
    print(f"{machine.kind} publish batch: {percentiles(publishes[100:])}")


class FakeLoop:
    """A 5 ms sleep-until thread making frames, recording how late each tick starts."""

    def __init__(self, machine: Machine) -> None:
        self.machine = machine
        self.latest: Frame | None = None
        self.lateness: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        due = time.perf_counter()
        seq = 0
        while not self._stop.is_set():
            due += PERIOD
            delay = due - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            self.lateness.append(max(time.perf_counter() - due, 0.0))
            self.latest = frame(self.machine, seq)
            seq += 1

    def run_for(self, seconds: float) -> None:
        self._thread.start()
        time.sleep(seconds)
        self._stop.set()
        self._thread.join()


def bench_rate(machine: Machine, rate_hz: float, seconds: float = 3.0) -> None:
    with SceneView(machine, rate_hz=rate_hz) as view:
        reader = Reader(view.port)
        time.sleep(0.5)
        loop = FakeLoop(machine)
        view.start(lambda: loop.latest)
        before_pub, before_recv = view.publishes, reader.received
        loop.run_for(seconds)
        sent, got = view.publishes - before_pub, reader.received - before_recv
        reader.close()
    print(
        f"{machine.kind} publisher at {rate_hz:.0f} Hz: {sent / seconds:.1f} batches/s sent, "
        f"{got / seconds:.1f} WebSocket messages/s received; 5 ms loop lateness "
        f"{percentiles(loop.lateness)}"
    )


def bench_loop_alone(machine: Machine, seconds: float = 3.0) -> None:
    loop = FakeLoop(machine)
    loop.run_for(seconds)
    print(f"5 ms loop alone: lateness {percentiles(loop.lateness)}")


def main() -> None:
    print(f"{platform.machine()}, Python {platform.python_version()}, viser {viser.__version__}")
    for kind in ("cfs", "sdt"):
        bench_batches(load_machine(kind))
    machine = load_machine("cfs")
    bench_loop_alone(machine)
    for rate in (30.0, 60.0):
        bench_rate(machine, rate)


if __name__ == "__main__":
    main()
