"""Storage speed and size: writer throughput, bytes per frame, append() cost, export speed.

Run: python benchmarks/bench_store.py   (prints figures; nothing is asserted)

The telemetry is a synthetic 10-minute CFS run shaped like real ones: G cycling between a 1.4 G
baseline and 9 G plateaus, gondola angles from the inverse kinematics, drive noise on the actual
joint values, felt quantities from the kinematics. A table of one row per frame, the layout the
store does not use, is measured beside it for comparison.
"""

from __future__ import annotations

import contextlib
import os
import platform
import sqlite3
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from app.store import Store, frame_dtype
from app.telemetry import Frame
from core import kinematics as kin
from core.machine import load_machine
from core.trajectory import PHASES

MACHINE = load_machine("cfs")
DT = MACHINE.interpolation_period_s


def synthetic_run(seconds: float) -> list[Frame]:
    n = round(seconds / DT)
    t = np.arange(n) * DT
    cycle = t % 60.0
    g_cmd = np.interp(cycle, [0, 5, 6.27, 21.27, 25.07, 60], [1.4, 1.4, 9, 9, 1.4, 1.4])
    w = np.sqrt(np.sqrt(g_cmd**2 - 1) * kin.STANDARD_GRAVITY / MACHINE.a1)
    dw = np.gradient(w, DT)
    roll, pitch = kin.gimbal_angles(*kin.arm_frame_g(MACHINE.a1, w, dw), 0.0, 0.0)
    q_cmd = np.column_stack([np.cumsum(w) * DT, roll, pitch])
    rng = np.random.default_rng(7)
    q = q_cmd + rng.normal(0, 1e-5, q_cmd.shape)
    dq = np.gradient(q_cmd, DT, axis=0) + rng.normal(0, 1e-4, q_cmd.shape)
    ddq = np.gradient(dq, DT, axis=0)
    felt = kin.felt_g(MACHINE, q, dq, ddq)
    g = np.linalg.norm(felt, axis=1)
    omega = kin.felt_angular_velocity(MACHINE, q, dq)
    coupling = kin.cross_coupling(MACHINE, q, dq)
    profile = cycle >= 5.0
    return [
        Frame(
            seq=i,
            t=float(t[i]),
            state="running",
            phase=PHASES[1] if profile[i] else PHASES[0],
            segment=int(cycle[i] // 10) if profile[i] else -1,
            g_cmd=float(g_cmd[i]) if profile[i] else None,
            g=float(g[i]),
            gx=float(felt[i, 0]),
            gy=float(felt[i, 1]),
            gz=float(felt[i, 2]),
            q_cmd=tuple(q_cmd[i].tolist()),
            q=tuple(q[i].tolist()),
            dq=tuple(dq[i].tolist()),
            ddq=tuple(ddq[i].tolist()),
            w=tuple(omega[i].tolist()),
            coupling=tuple(coupling[i].tolist()),
        )
        for i in range(n)
    ]


def database_bytes(path: Path) -> int:
    with contextlib.closing(sqlite3.connect(path)) as conn:
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        free = conn.execute("PRAGMA freelist_count").fetchone()[0]
        page = conn.execute("PRAGMA page_size").fetchone()[0]
    return os.path.getsize(path) - free * page


def new_run(store: Store) -> int:
    return store.create_run("bench", "ror-9g", "{}", MACHINE, started_by="instructor")


def wait_written(recorder, count: int) -> None:
    while recorder.status().frames_written + recorder.status().frames_failed < count:
        time.sleep(0.0005)


def bytes_per_frame(folder: Path, frames: list[Frame], batch: int) -> float:
    """Size on disk with batches as the writer makes them at 200 Hz (`batch` frames each)."""
    path = folder / f"size-{batch}.db"
    with Store(path) as store:
        run_id = new_run(store)
    empty = database_bytes(path)
    with Store(path) as store:
        recorder = store.recorder(run_id, flush_interval_s=0.001)
        for start in range(0, len(frames), batch):
            for frame in frames[start : start + batch]:
                recorder.append(frame)
            wait_written(recorder, start + batch)
            time.sleep(0.002)  # let the writer take exactly this batch, not two
        recorder.close()
    return (database_bytes(path) - empty) / len(frames)


def row_per_frame_bytes(folder: Path, frames: list[Frame], batch: int) -> tuple[float, float]:
    """The alternative layout: one row per frame with a column per value. (B/frame, frames/s)."""
    path = folder / "rows.db"
    conn = sqlite3.connect(path, isolation_level=None)
    conn.execute("PRAGMA journal_mode = WAL")
    conn.execute("PRAGMA synchronous = NORMAL")
    names = ["seq", "t", "g_cmd", "g", "gx", "gy", "gz"]
    names += [f"{k}{i}" for k in ("q", "dq", "ddq", "q_cmd") for i in (1, 2, 3)]
    names += ["wx", "wy", "wz", "cx", "cy", "cz", "segment", "phase", "state"]
    conn.execute(
        f"CREATE TABLE frames (run_id INTEGER, frame INTEGER, {', '.join(names)},"
        " PRIMARY KEY (run_id, frame)) WITHOUT ROWID"
    )
    rows = [
        (
            *(1, i, f.seq, f.t, f.g_cmd, f.g, f.gx, f.gy, f.gz),
            *(*f.q, *f.dq, *f.ddq, *f.q_cmd, *f.w, *f.coupling),
            *(f.segment, PHASES.index(f.phase), 1),
        )
        for i, f in enumerate(frames)
    ]
    insert = f"INSERT INTO frames VALUES ({', '.join('?' * (len(names) + 2))})"
    start = time.perf_counter()
    for first in range(0, len(rows), batch):
        conn.execute("BEGIN")
        conn.executemany(insert, rows[first : first + batch])
        conn.execute("COMMIT")
    rate = len(rows) / (time.perf_counter() - start)
    conn.close()
    return database_bytes(path) / len(frames), rate


def writer_throughput(folder: Path, frames: list[Frame]) -> float:
    """Frames/s the writer stores when handed frames as fast as append() takes them."""
    with Store(folder / "throughput.db") as store:
        recorder = store.recorder(new_run(store), capacity=len(frames) + 1)
        start = time.perf_counter()
        for frame in frames:
            recorder.append(frame)
        wait_written(recorder, len(frames))
        elapsed = time.perf_counter() - start
        recorder.close()
    return len(frames) / elapsed


def append_cost(folder: Path, frames: list[Frame], *, pace: float) -> tuple[np.ndarray, ...]:
    """Duration of each append() call in us while the writer works (`pace` s between calls), and
    how late each tick of such a paced loop woke up, us, with the recorder and without one."""
    costs = np.empty(len(frames))
    late = np.zeros(len(frames))
    with Store(folder / f"append-{pace}.db") as store:
        recorder = store.recorder(new_run(store), capacity=len(frames) + 1)
        clock = time.perf_counter_ns
        next_tick = time.perf_counter()
        for i, frame in enumerate(frames):
            if pace:
                next_tick += pace
                late[i] = sleep_until(next_tick)
            start = clock()
            recorder.append(frame)
            costs[i] = (clock() - start) / 1e3
        recorder.close()
    baseline = np.zeros(len(frames))
    if pace:
        next_tick = time.perf_counter()
        for i in range(len(frames)):
            next_tick += pace
            baseline[i] = sleep_until(next_tick)
    return costs, late, baseline


def sleep_until(deadline: float) -> float:
    """Sleep to a perf_counter deadline; returns how late the wake-up was, us."""
    delay = deadline - time.perf_counter()
    if delay > 0:
        time.sleep(delay)
    return max(0.0, time.perf_counter() - deadline) * 1e6


def export_speed(folder: Path, frames: list[Frame]) -> dict[str, float]:
    with Store(folder / "export.db") as store:
        run_id = new_run(store)
        with store.recorder(run_id, capacity=len(frames) + 1) as recorder:
            for frame in frames:
                recorder.append(frame)
        timings = {}
        start = time.perf_counter()
        size = sum(len(chunk) for chunk in store.telemetry_csv(run_id))
        timings["csv rows/s"] = len(frames) / (time.perf_counter() - start)
        timings["csv bytes/row"] = size / len(frames)
        start = time.perf_counter()
        store.run_series(run_id)
        timings["series (all frames) frames/s"] = len(frames) / (time.perf_counter() - start)
        start = time.perf_counter()
        store.run_series(run_id, max_points=2000, pick="peak")
        timings["series max_points=2000 peak, ms"] = (time.perf_counter() - start) * 1e3
    return timings


def spread(us: np.ndarray) -> str:
    p50, p99 = np.percentile(us, [50, 99])
    return f"p50 {p50:.2f} us, p99 {p99:.2f} us, max {us.max():.1f} us"


def main() -> None:
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, SQLite {sqlite3.sqlite_version}, "
        f"numpy {np.__version__}"
    )
    frames = synthetic_run(600.0)
    record = frame_dtype(MACHINE.n_axes).itemsize
    print(f"synthetic CFS run: {len(frames)} frames (10 min at 200 Hz), record {record} B raw")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for batch, interval in ((50, 0.25), (100, 0.5), (200, 1.0)):
            size = bytes_per_frame(folder, frames, batch)
            print(
                f"on disk, batches of {batch} (flush every {interval} s): {size:.1f} B/frame, "
                f"{size * 200 * 3600 / 1e6:.0f} MB per hour"
            )
        size, rate = row_per_frame_bytes(folder, frames, 100)
        print(
            f"alternative, one row per frame (batches of 100): {size:.1f} B/frame, "
            f"insert {rate:,.0f} frames/s"
        )
        print(f"writer throughput: {writer_throughput(folder, frames):,.0f} frames/s sustained")
        for label, pace, count in (("flat out", 0.0, len(frames)), ("at 200 Hz", DT, 2000)):
            costs, late, baseline = append_cost(folder, frames[:count], pace=pace)
            print(f"append() {label}, {count} calls: {spread(costs)} (timer overhead ~0.1 us)")
            if pace:
                print(f"  tick wake-up lateness of that loop: {spread(late)}")
                print(f"  the same loop without a recorder:  {spread(baseline)}")
        for name, value in export_speed(folder, frames).items():
            print(f"export: {name} {value:,.1f}")


if __name__ == "__main__":
    sys.exit(main())
