"""The console's database: uploaded profiles, runs with their outcome and summary, telemetry.

Thread safety: one connection serves every API thread, serialised by a lock. Statements are short
(milliseconds), the console has a handful of users, and a single connection keeps file handles and
memory bounded however many worker threads FastAPI starts. Long reads (a CSV export, a series) take
the lock once per page of batches, so other requests interleave with them. Each `Recorder` writes
telemetry on its own connection in its own thread and never waits for this lock; WAL lets its
writes proceed while the API reads, and the rare overlap of two writers waits in SQLite's busy
handler (`busy_timeout_s`).
"""

from __future__ import annotations

import json
import math
import os
import re
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime
from pathlib import Path
from typing import get_args

from core.errors import InvalidInput, Issue
from core.machine import Machine, machine_from_dict

from . import _checks, _codec, _readback
from ._checks import MAX_NOTES_CHARS, MAX_REASON_CHARS
from ._recorder import Recorder, _Totals
from ._records import (
    AlarmChange,
    Outcome,
    ProfileKind,
    RunAlreadyEnded,
    RunInfo,
    RunRecord,
    RunSeries,
    RunSummary,
    SeriesPick,
    StoredProfile,
    StoreError,
    StoreWriteError,
    UnknownProfile,
    UnknownRun,
    utc_now,
)
from ._schema import check_version, connect, create_or_check, transaction

UPLOADED_ID_PREFIX = "u-"
_UPLOADED_ID = re.compile(r"u-([1-9][0-9]{0,17})")

_PAGE_BATCHES = 32
"""Telemetry batches read per lock hold (about 16 s of a run at the default flush interval)."""

_RUN_INFO_COLUMNS = (
    "id, trainee, profile_id, machine_name, started_at, started_by, ended_at, outcome,"
    " aborted_by, abort_reason, notes, period_s, frames, frames_lost, peak_g, frames_above_4g,"
    " frames_above_6g, frames_above_8g, last_t"
)


def is_uploaded_profile_id(profile_id: str) -> bool:
    """True for ids the store hands out ("u-<n>"); built-in ids are library file names."""
    return _UPLOADED_ID.fullmatch(profile_id) is not None


class Store:
    """The SQLite database of one console (WAL journal, synchronous=NORMAL, foreign keys on).

    A database the program cannot write (read-only file or folder) opens read-only: reads work,
    writes raise StoreWriteError, `writable` is False and `read_only_reason` says why.
    `max_size_bytes` caps the database file (PRAGMA max_page_count on every connection); at the
    cap writes fail as on a full disk.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        max_size_bytes: int | None = None,
        busy_timeout_s: float = 5.0,
    ) -> None:
        self.path = Path(path)
        self._max_size_bytes = max_size_bytes
        self._busy_timeout_s = busy_timeout_s
        self._lock = threading.Lock()
        self._conn, self.read_only_reason = self._open()
        self._conn.row_factory = sqlite3.Row

    @property
    def writable(self) -> bool:
        return self.read_only_reason is None

    def close(self) -> None:
        with self._lock:
            self._conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # Profiles.

    def add_profile(
        self,
        name: str,
        profile_json: str,
        *,
        kind: ProfileKind = "json",
        source: str | None = None,
    ) -> str:
        """Store an uploaded profile; returns its id "u-<n>" (never reused, never a built-in id).

        `profile_json` is the validated profile as JSON text; `source` the uploaded text (for a
        JSON upload it defaults to `profile_json`; a CSV upload must give it).
        """
        issues = _checks.name_issues("name", name)
        issues += _checks.json_object_issues("profile_json", profile_json)
        if kind not in get_args(ProfileKind):
            issues.append(Issue("kind", kind, "must be 'json' or 'csv'"))
        if source is None and kind == "csv":
            issues.append(Issue("source", None, "a CSV profile keeps its uploaded text: give it"))
        source = profile_json if source is None else source
        issues += _checks.text_issues("source", source, max_chars=_checks.MAX_PROFILE_CHARS)
        if issues:
            raise InvalidInput("profile", issues)
        with self._writing() as conn:
            cursor = conn.execute(
                "INSERT INTO profiles (name, kind, profile_json, source, created_at)"
                " VALUES (?, ?, ?, ?, ?)",
                (name, kind, profile_json, source, utc_now()),
            )
            return f"{UPLOADED_ID_PREFIX}{cursor.lastrowid}"

    def list_profiles(self) -> list[StoredProfile]:
        """Uploaded profiles, oldest first."""
        rows = self._rows("SELECT * FROM profiles ORDER BY seq")
        return [_profile(row) for row in rows]

    def get_profile(self, profile_id: str) -> StoredProfile:
        rows = self._rows("SELECT * FROM profiles WHERE seq = ?", (_profile_seq(profile_id),))
        if not rows:
            raise UnknownProfile(profile_id)
        return _profile(rows[0])

    def delete_profile(self, profile_id: str) -> None:
        """Delete an uploaded profile (runs keep their own snapshot); UnknownProfile if none."""
        seq = _profile_seq(profile_id)
        with self._writing() as conn:
            if conn.execute("DELETE FROM profiles WHERE seq = ?", (seq,)).rowcount == 0:
                raise UnknownProfile(profile_id)

    # Runs.

    def create_run(
        self,
        trainee: str,
        profile_id: str,
        profile_json: str,
        machine: Machine,
        *,
        started_by: str,
        started_at: str | datetime | None = None,
    ) -> int:
        """Open a run; returns its id. `profile_json` and `machine` are kept as snapshots.

        started_at: ISO 8601 with a UTC offset (or an aware datetime), default now.
        started_by: who started it (role or name).
        """
        issues = _checks.name_issues("trainee", trainee)
        issues += _checks.name_issues("profile_id", profile_id)
        issues += _checks.json_object_issues("profile_json", profile_json)
        issues += _checks.name_issues("started_by", started_by)
        started = _checks.moment("started_at", started_at, issues)
        if not isinstance(machine, Machine):
            kind = type(machine).__name__
            issues.append(Issue("machine", None, f"must be a Machine, not {kind}"))
        if issues:
            raise InvalidInput("run", issues)
        with self._writing() as conn:
            cursor = conn.execute(
                "INSERT INTO runs (trainee, profile_id, profile_json, machine_name, machine_json,"
                " n_axes, period_s, started_at, started_by) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    trainee,
                    profile_id,
                    profile_json,
                    machine.name,
                    json.dumps(machine.to_contract()),
                    machine.n_axes,
                    machine.interpolation_period_s,
                    started,
                    started_by,
                ),
            )
            return int(cursor.lastrowid)

    def finish_run(
        self,
        run_id: int,
        outcome: Outcome,
        *,
        ended_at: str | datetime | None = None,
        aborted_by: str | None = None,
        abort_reason: str | None = None,
    ) -> None:
        """Close a run with its outcome (close its Recorder first). ended_at default now.

        aborted_by / abort_reason: who stopped it and why (not for a completed run).
        RunAlreadyEnded if it has an outcome already.
        """
        issues: list[Issue] = []
        if outcome not in get_args(Outcome):
            choices = ", ".join(get_args(Outcome))
            issues.append(Issue("outcome", outcome, f"must be one of {choices}"))
        ended = _checks.moment("ended_at", ended_at, issues)
        for field, value in (("aborted_by", aborted_by), ("abort_reason", abort_reason)):
            if value is None:
                continue
            if outcome == "completed":
                issues.append(Issue(field, value, "a completed run was not stopped by anyone"))
            issues += _checks.text_issues(field, value, max_chars=MAX_REASON_CHARS)
        if issues:
            raise InvalidInput(f"run {run_id}", issues)
        with self._writing() as conn:
            row = conn.execute(
                "SELECT started_at, ended_at, outcome FROM runs WHERE id = ?", (run_id,)
            ).fetchone()
            if row is None:
                raise UnknownRun(run_id)
            if row["ended_at"] is not None:
                raise RunAlreadyEnded(run_id, row["outcome"], row["ended_at"])
            if ended < row["started_at"]:
                raise InvalidInput(
                    f"run {run_id}",
                    [Issue("ended_at", ended, f"is before the start {row['started_at']}")],
                )
            conn.execute(
                "UPDATE runs SET outcome = ?, ended_at = ?, aborted_by = ?, abort_reason = ?"
                " WHERE id = ?",
                (outcome, ended, aborted_by, abort_reason, run_id),
            )

    def set_notes(self, run_id: int, notes: str) -> None:
        """Replace the instructor's notes of a run (any time, also after it ended)."""
        issues = _checks.text_issues("notes", notes, max_chars=MAX_NOTES_CHARS)
        if issues:
            raise InvalidInput(f"run {run_id}", issues)
        with self._writing() as conn:
            cursor = conn.execute("UPDATE runs SET notes = ? WHERE id = ?", (notes, run_id))
            if cursor.rowcount == 0:
                raise UnknownRun(run_id)

    def list_runs(
        self, *, limit: int = 100, offset: int = 0, trainee: str | None = None
    ) -> list[RunInfo]:
        """Runs newest first, with their summary figures; `trainee` filters by exact name."""
        issues = []
        if not (isinstance(limit, int) and 1 <= limit <= 10_000):
            issues.append(Issue("limit", limit, "must be an integer from 1 to 10000"))
        if not (isinstance(offset, int) and offset >= 0):
            issues.append(Issue("offset", offset, "must be an integer >= 0"))
        if issues:
            raise InvalidInput("run list", issues)
        where, params = ("WHERE trainee = ?", (trainee,)) if trainee is not None else ("", ())
        rows = self._rows(
            f"SELECT {_RUN_INFO_COLUMNS} FROM runs {where} ORDER BY id DESC LIMIT ? OFFSET ?",
            (*params, limit, offset),
        )
        return [_run_info(row) for row in rows]

    def get_run(self, run_id: int) -> RunRecord:
        row = self._run_row(run_id, f"{_RUN_INFO_COLUMNS}, profile_json, machine_json")
        info = _run_info(row)
        return RunRecord(
            **{f: getattr(info, f) for f in RunInfo.__dataclass_fields__},
            profile_json=row["profile_json"],
            machine_json=row["machine_json"],
        )

    def mark_interrupted(self) -> list[int]:
        """Call once at start-up, before any run starts: every run left open (the server died)
        gets the outcome "interrupted", ended at the wall-clock time of its last stored telemetry
        (its start if it has none). Returns their ids, oldest first."""
        with self._writing() as conn:
            ids = [row[0] for row in conn.execute("SELECT id FROM runs WHERE ended_at IS NULL")]
            conn.execute(
                "UPDATE runs SET outcome = 'interrupted',"
                " ended_at = coalesce(last_telemetry_at, started_at) WHERE ended_at IS NULL"
            )
        return sorted(ids)

    # Telemetry.

    def recorder(
        self, run_id: int, *, capacity: int = 12_000, flush_interval_s: float = 0.5
    ) -> Recorder:
        """Start recording an open run's frames (see Recorder).

        capacity: frames the queue holds while the writer is behind (12 000 = 60 s at 200 Hz).
        flush_interval_s: the writer stores what is queued this often (at most 1 s), so a kill -9
        loses at most about this much telemetry.
        """
        issues = []
        if not (isinstance(capacity, int) and capacity >= 1):
            issues.append(Issue("capacity", capacity, "must be an integer >= 1"))
        if not (isinstance(flush_interval_s, int | float) and 0 < flush_interval_s <= 1.0):
            issues.append(Issue("flush_interval_s", flush_interval_s, "must be in (0, 1] s"))
        if issues:
            raise InvalidInput("recorder", issues)
        row = self._run_row(
            run_id,
            "ended_at, outcome, n_axes, frames, frames_lost, peak_g, frames_above_4g,"
            " frames_above_6g, frames_above_8g, last_t",
        )
        if row["ended_at"] is not None:
            raise RunAlreadyEnded(run_id, row["outcome"], row["ended_at"])
        totals = _Totals(
            frames=row["frames"],
            peak_g=row["peak_g"],
            above=(row["frames_above_4g"], row["frames_above_6g"], row["frames_above_8g"]),
            last_t=row["last_t"],
        )
        return Recorder(
            self._writer_connection,
            run_id,
            n_axes=row["n_axes"],
            totals=totals,
            frames_lost=row["frames_lost"],
            capacity=capacity,
            flush_interval_s=flush_interval_s,
        )

    def telemetry_csv(
        self, run_id: int, *, commanded: bool = False, chunk_frames: int = 4000
    ) -> Iterator[str]:
        """The run's stored frames as the trajectory CSV of DESIGN.md, in chunks of text.

        Columns t, phase, segment, g_cmd, g, gx, gy, gz, q1..qN, dq1..dqN, ddq1..ddqN, wx, wy, wz
        (`commanded` adds q1_cmd..qN_cmd), values exactly as appended; phase is empty for idle
        frames, g_cmd empty where the frame had None. UnknownRun is raised here, before the first
        chunk. A run still recording yields what is stored so far.
        """
        record = self.get_run(run_id)
        machine = machine_from_dict(json.loads(record.machine_json), source=f"run {run_id}")
        batches = self._batches(run_id, machine.n_axes)
        return _readback.csv_chunks(
            batches, machine, commanded=commanded, chunk_frames=chunk_frames
        )

    def run_series(
        self,
        run_id: int,
        *,
        max_points: int | None = None,
        pick: SeriesPick = "every",
        start_s: float | None = None,
        end_s: float | None = None,
    ) -> RunSeries:
        """Stored frames as arrays, optionally within run times [start_s, end_s] and decimated.

        With `max_points` the frames are taken in groups of `stride` = ceil(count / max_points):
        pick "every" keeps the first of each group (even spacing, for replay), "peak" the frame of
        highest G (for plots: no G peak is hidden). Without it every frame is returned.
        """
        issues = []
        if max_points is not None and not (isinstance(max_points, int) and max_points >= 1):
            issues.append(Issue("max_points", max_points, "must be an integer >= 1"))
        if pick not in get_args(SeriesPick):
            issues.append(Issue("pick", pick, "must be 'every' or 'peak'"))
        for field, value in (("start_s", start_s), ("end_s", end_s)):
            if value is not None and not (isinstance(value, int | float) and math.isfinite(value)):
                issues.append(Issue(field, value, "must be a finite time in s"))
        if not issues and start_s is not None and end_s is not None and end_s < start_s:
            issues.append(Issue("end_s", end_s, f"must not be before start_s = {start_s}"))
        if issues:
            raise InvalidInput(f"run {run_id} series", issues)
        row = self._run_row(run_id, "n_axes, frames")
        n_axes = row["n_axes"]
        lo = -math.inf if start_s is None else float(start_s)
        hi = math.inf if end_s is None else float(end_s)
        windowed = start_s is not None or end_s is not None
        count = self._frames_between(run_id, lo, hi) if windowed else row["frames"]
        stride = 1 if max_points is None else max(1, math.ceil(count / max_points))
        batches = self._batches(run_id, n_axes, t_min=lo, t_max=hi)
        return _readback.series(batches, n_axes, stride=stride, pick=pick, window=(lo, hi))

    def run_alarms(self, run_id: int) -> list[AlarmChange]:
        """Every change of the set of active alarms over the run's stored frames."""
        n_axes = self._run_row(run_id, "n_axes")["n_axes"]
        return _readback.alarm_changes(self._batches(run_id, n_axes))

    # Internals.

    def _open(self) -> tuple[sqlite3.Connection, str | None]:
        if not self.path.exists():
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise StoreError(
                    f"cannot create the folder {self.path.parent} for the run database: "
                    f"{exc.strerror}"
                ) from None
        conn = None
        try:
            conn = self._connection(str(self.path), check_same_thread=False)
            create_or_check(conn)
            return conn, None
        except sqlite3.OperationalError as exc:
            if conn is not None:
                conn.close()
            if not self.path.exists():
                raise StoreError(f"cannot create the run database {self.path}: {exc}") from None
            return self._open_read_only(), _why_read_only(self.path, exc)
        except (sqlite3.DatabaseError, ValueError) as exc:
            if conn is not None:
                conn.close()
            raise StoreError(f"{self.path} is not usable as the run database: {exc}") from None

    def _open_read_only(self) -> sqlite3.Connection:
        # A WAL reader needs the -shm/-wal files beside the database; in a read-only folder they
        # cannot be made, and "immutable" reads the main file alone. Nobody can be writing it
        # then: a writer would need those same files.
        uri = self.path.resolve().as_uri()
        problem: Exception | None = None
        for flags in ("mode=ro", "mode=ro&immutable=1"):
            conn = None
            try:
                conn = self._connection(f"{uri}?{flags}", uri=True, check_same_thread=False)
                check_version(conn)
                return conn
            except (sqlite3.Error, ValueError) as exc:
                problem = exc
                if conn is not None:
                    conn.close()
        raise StoreError(f"cannot read the run database {self.path}: {problem}")

    def _connection(
        self, target: str, *, uri: bool = False, check_same_thread: bool = True
    ) -> sqlite3.Connection:
        return connect(
            target,
            uri=uri,
            busy_timeout_s=self._busy_timeout_s,
            max_size_bytes=self._max_size_bytes,
            check_same_thread=check_same_thread,
        )

    def _writer_connection(self) -> sqlite3.Connection:
        """A connection for a recorder's writer thread (opened in that thread)."""
        return self._connection(str(self.path))

    @contextmanager
    def _writing(self) -> Iterator[sqlite3.Connection]:
        """One write transaction on the API connection; SQLite refusals become StoreWriteError."""
        if self.read_only_reason is not None:
            raise StoreWriteError(
                f"the run database {self.path} is read-only ({self.read_only_reason})"
            )
        with self._lock:
            try:
                with transaction(self._conn):
                    yield self._conn
            except sqlite3.OperationalError as exc:
                raise StoreWriteError(f"cannot write the run database {self.path}: {exc}") from None

    def _rows(self, sql: str, params: tuple = ()) -> list[sqlite3.Row]:
        with self._lock:
            try:
                return self._conn.execute(sql, params).fetchall()
            except sqlite3.OperationalError as exc:
                raise StoreError(f"cannot read the run database {self.path}: {exc}") from None

    def _run_row(self, run_id: int, columns: str) -> sqlite3.Row:
        if not isinstance(run_id, int) or isinstance(run_id, bool):
            raise UnknownRun(run_id)
        rows = self._rows(f"SELECT {columns} FROM runs WHERE id = ?", (run_id,))
        if not rows:
            raise UnknownRun(run_id)
        return rows[0]

    def _frames_between(self, run_id: int, lo: float, hi: float) -> int:
        """Frames in batches that reach into [lo, hi] (an upper bound of the frames inside)."""
        rows = self._rows(
            "SELECT coalesce(sum(n), 0) FROM telemetry WHERE run_id = ? AND t_max >= ?"
            " AND t_min <= ?",
            (run_id, lo, hi),
        )
        return int(rows[0][0])

    def _batches(
        self, run_id: int, n_axes: int, *, t_min: float = -math.inf, t_max: float = math.inf
    ) -> Iterator[_readback.Batch]:
        """(first frame position, records, alarms JSON) of each stored batch, in order; the lock
        is held for one page of batches at a time."""
        after = -1
        while True:
            rows = self._rows(
                "SELECT first, n, frames, alarms FROM telemetry WHERE run_id = ? AND first > ?"
                " AND t_max >= ? AND t_min <= ? ORDER BY first LIMIT ?",
                (run_id, after, t_min, t_max, _PAGE_BATCHES),
            )
            if not rows:
                return
            for row in rows:
                yield row["first"], _codec.decode(row["frames"], row["n"], n_axes), row["alarms"]
            after = rows[-1]["first"]


def _why_read_only(path: Path, exc: sqlite3.Error) -> str:
    if not os.access(path, os.W_OK):
        return f"the file is not writable: {exc}"
    if not os.access(path.parent, os.W_OK):
        return f"the folder is not writable, so SQLite cannot make its -wal/-shm files: {exc}"
    return str(exc)


def _profile_seq(profile_id: object) -> int:
    match = _UPLOADED_ID.fullmatch(profile_id) if isinstance(profile_id, str) else None
    if match is None:
        raise UnknownProfile(profile_id)
    return int(match.group(1))


def _profile(row: sqlite3.Row) -> StoredProfile:
    return StoredProfile(
        id=f"{UPLOADED_ID_PREFIX}{row['seq']}",
        name=row["name"],
        kind=row["kind"],
        profile_json=row["profile_json"],
        source=row["source"],
        created_at=row["created_at"],
    )


def _run_info(row: sqlite3.Row) -> RunInfo:
    period = row["period_s"]
    return RunInfo(
        id=row["id"],
        trainee=row["trainee"],
        profile_id=row["profile_id"],
        machine_name=row["machine_name"],
        started_at=row["started_at"],
        started_by=row["started_by"],
        ended_at=row["ended_at"],
        outcome=row["outcome"],
        aborted_by=row["aborted_by"],
        abort_reason=row["abort_reason"],
        notes=row["notes"],
        summary=RunSummary(
            frames=row["frames"],
            frames_lost=row["frames_lost"],
            peak_g=row["peak_g"],
            above_4g_s=row["frames_above_4g"] * period,
            above_6g_s=row["frames_above_6g"] * period,
            above_8g_s=row["frames_above_8g"] * period,
            duration_s=row["frames"] * period,
            last_t=row["last_t"],
        ),
    )
