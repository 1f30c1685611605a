"""Full-rate telemetry: the real-time thread hands frames over, a writer thread stores them.

Threading invariants:
- `append` runs on the real-time loop thread. It takes no lock and does no I/O: a length check and
  `deque.append`, both atomic under the GIL. Only the writer thread removes frames, so the length
  seen by the (single) producer can only shrink before its append: the bound holds.
- Each counter has one writing thread (appended/dropped: the producer; written/failed/error: the
  writer), so plain attribute updates are safe and `status()` is a consistent-enough snapshot.
- The writer owns its own SQLite connection (opened in its thread). Every batch is one
  transaction holding the frames and the updated run summary, so after a kill -9 the database
  holds whole batches whose summary matches them; at most one flush interval plus the batch being
  written is lost.
- The writer never dies of a write error: it keeps the message as `error`, counts the frames as
  failed, and tries again with the next batch (disk space may come back).
"""

from __future__ import annotations

import sqlite3
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from app.telemetry import Frame

from . import _codec
from ._records import G_THRESHOLDS, utc_now
from ._schema import transaction

MAX_BATCH_FRAMES = 400
"""Largest batch per transaction (2 s at 200 Hz) when a backlog is written out. Packing one holds
the GIL for about 1-2 ms, well inside the 5 ms switch interval, so the real-time thread never
waits long for the interpreter while the writer catches up."""

_INSERT = (
    "INSERT INTO telemetry (run_id, first, n, t_min, t_max, frames, alarms)"
    " VALUES (?, ?, ?, ?, ?, ?, ?)"
)
_UPDATE = (
    "UPDATE runs SET frames = ?, frames_lost = ?, peak_g = ?, frames_above_4g = ?,"
    " frames_above_6g = ?, frames_above_8g = ?, last_t = ?, last_telemetry_at = ? WHERE id = ?"
)


@dataclass(frozen=True)
class RecorderStatus:
    """What the console shows about recording. Lost frames = dropped + failed."""

    frames_appended: int
    frames_written: int
    frames_dropped: int
    """Refused by append because the queue was full (the writer could not keep up)."""
    frames_failed: int
    """Taken by the writer but not stored (write error, or a malformed frame)."""
    pending: int
    error: str | None
    """The latest write problem; None again once a later batch is stored."""
    last_error: str | None
    """The latest problem even after recovery, with its wall-clock time."""

    @property
    def frames_lost(self) -> int:
        return self.frames_dropped + self.frames_failed


@dataclass(frozen=True)
class _Totals:
    """Running summary of the stored frames (the values in the run's row)."""

    frames: int
    peak_g: float | None
    above: tuple[int, ...]
    last_t: float | None

    def plus(self, records: np.ndarray) -> _Totals:
        g = records["g"]
        finite = g[np.isfinite(g)]
        peak = self.peak_g
        if finite.size:
            batch_peak = float(finite.max())
            peak = batch_peak if peak is None else max(peak, batch_peak)
        return _Totals(
            frames=self.frames + len(records),
            peak_g=peak,
            above=tuple(
                n + int(np.count_nonzero(g > limit))
                for n, limit in zip(self.above, G_THRESHOLDS, strict=True)
            ),
            last_t=float(records["t"][-1]),
        )


class Recorder:
    """Records one run's frames. Make it with `Store.recorder(run_id)`; `close()` when the run
    ends (or use it as a context manager), then `Store.finish_run`."""

    def __init__(
        self,
        connect: Callable[[], sqlite3.Connection],
        run_id: int,
        *,
        n_axes: int,
        totals: _Totals,
        frames_lost: int,
        capacity: int,
        flush_interval_s: float,
    ) -> None:
        self.run_id = run_id
        self._connect = connect
        self._n_axes = n_axes
        self._totals = totals
        self._lost_before = frames_lost
        self._lost_stored = frames_lost
        self._capacity = capacity
        self._flush_interval_s = flush_interval_s
        self._pending: deque[Frame] = deque()
        self._closing = False
        self._appended = 0
        self._dropped = 0
        self._abandoned = 0
        self._written = 0
        self._failed = 0
        self._error: str | None = None
        self._last_error: str | None = None
        self._conn: sqlite3.Connection | None = None
        """The writer thread's own connection, opened (and re-tried) there."""
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._run, name=f"telemetry-writer-run-{run_id}", daemon=True
        )
        self._thread.start()

    def append(self, frame: Frame) -> bool:
        """Queue a frame for storage: O(1), never blocks, never raises.

        False when the frame was dropped (queue full, or the recorder is closed); drops are
        counted in the status.
        """
        if self._closing or len(self._pending) >= self._capacity:
            self._dropped += 1
            return False
        self._pending.append(frame)
        self._appended += 1
        return True

    @property
    def error(self) -> str | None:
        """The latest write problem, None when the last batch was stored."""
        return self._error

    @property
    def frames_lost(self) -> int:
        return self._dropped + self._abandoned + self._failed

    def status(self) -> RecorderStatus:
        return RecorderStatus(
            frames_appended=self._appended,
            frames_written=self._written,
            frames_dropped=self._dropped + self._abandoned,
            frames_failed=self._failed,
            pending=len(self._pending),
            error=self._error,
            last_error=self._last_error,
        )

    def close(self, *, timeout_s: float = 10.0) -> RecorderStatus:
        """Stop taking frames, store what is queued (waiting up to `timeout_s`), and stop."""
        self._closing = True
        self._stop.set()
        self._thread.join(timeout_s)
        if not self._thread.is_alive():
            # Frames that slipped in after the writer's last look are counted, never hidden (in
            # their own counter: `_dropped` belongs to the producer thread).
            self._abandoned = len(self._pending)
            self._pending.clear()
        return self.status()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # Writer thread.

    def _run(self) -> None:
        while True:
            stopping = self._stop.wait(self._flush_interval_s)
            while self._pending:
                count = min(len(self._pending), MAX_BATCH_FRAMES)
                self._store([self._pending.popleft() for _ in range(count)])
            if stopping:
                break
        if self._conn is not None:
            self._store_losses(self._conn)
            self._conn.close()

    def _store(self, frames: list[Frame]) -> None:
        """Store one batch; every frame ends up counted as written or failed, exactly once."""
        try:
            packed = _codec.pack(frames, self._n_axes)
        except Exception as exc:  # a bug must not stop the recording of later frames
            self._fail(len(frames), f"telemetry writer error: {exc!r}")
            return
        if packed.rejected:
            self._fail(
                len(packed.rejected),
                f"{len(packed.rejected)} malformed frame(s) not stored, e.g. {packed.rejected[0]}",
            )
        if not len(packed.records):
            return
        try:
            if self._conn is None:
                self._conn = self._connect()
            self._write(self._conn, packed)
        except sqlite3.Error as exc:
            self._fail(len(packed.records), f"cannot store telemetry: {exc}")
        except Exception as exc:  # as above
            self._fail(len(packed.records), f"telemetry writer error: {exc!r}")
        else:
            if not packed.rejected:
                self._error = None

    def _write(self, conn: sqlite3.Connection, packed: _codec.PackedFrames) -> None:
        """The batch and the run's new summary, in one transaction."""
        records = packed.records
        totals = self._totals.plus(records)
        lost = self._lost_before + self._dropped + self._failed
        with transaction(conn):
            conn.execute(
                _INSERT,
                (
                    self.run_id,
                    self._totals.frames,
                    len(records),
                    float(records["t"].min()),
                    float(records["t"].max()),
                    _codec.encode(records),
                    _codec.encode_alarms(packed.alarms),
                ),
            )
            conn.execute(
                _UPDATE,
                (
                    totals.frames,
                    lost,
                    totals.peak_g,
                    *totals.above,
                    totals.last_t,
                    utc_now(),
                    self.run_id,
                ),
            )
        self._totals = totals
        self._lost_stored = lost
        self._written += len(records)

    def _store_losses(self, conn: sqlite3.Connection) -> None:
        """Frames dropped after the last batch still reach the run's row (best effort)."""
        lost = self._lost_before + self._dropped + self._failed
        if lost == self._lost_stored:
            return
        try:
            with transaction(conn):
                conn.execute("UPDATE runs SET frames_lost = ? WHERE id = ?", (lost, self.run_id))
        except sqlite3.Error as exc:
            self._fail(0, f"cannot store the count of lost frames: {exc}")

    def _fail(self, frames: int, message: str) -> None:
        self._failed += frames
        self._error = message
        self._last_error = f"{message} (at {utc_now()})"
