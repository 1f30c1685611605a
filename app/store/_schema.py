"""The database file: where it lives, how a connection is set up, the schema and its version."""

from __future__ import annotations

import math
import os
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

SCHEMA_VERSION = 1

# Profiles get their id from `seq` ("u-<seq>"); AUTOINCREMENT never hands out a number again, so
# an id a run refers to cannot later name another profile. Run summary columns are counts of
# frames; the store turns them into seconds with the run's period. A telemetry row is one batch of
# frames (see _codec), `first` its position among the run's stored frames; t_min and t_max bound
# its run times for window queries.
_TABLES = (
    """CREATE TABLE schema_version (version INTEGER NOT NULL)""",
    """CREATE TABLE profiles (
        seq INTEGER PRIMARY KEY AUTOINCREMENT,
        name TEXT NOT NULL,
        kind TEXT NOT NULL CHECK (kind IN ('json', 'csv')),
        profile_json TEXT NOT NULL,
        source TEXT NOT NULL,
        created_at TEXT NOT NULL
    )""",
    """CREATE TABLE runs (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        trainee TEXT NOT NULL,
        profile_id TEXT NOT NULL,
        profile_json TEXT NOT NULL,
        machine_name TEXT NOT NULL,
        machine_json TEXT NOT NULL,
        n_axes INTEGER NOT NULL,
        period_s REAL NOT NULL,
        started_at TEXT NOT NULL,
        started_by TEXT NOT NULL,
        ended_at TEXT,
        outcome TEXT CHECK (
            outcome IN ('completed', 'aborted', 'estopped', 'faulted', 'interrupted')
        ),
        aborted_by TEXT,
        abort_reason TEXT,
        notes TEXT NOT NULL DEFAULT '',
        frames INTEGER NOT NULL DEFAULT 0,
        frames_lost INTEGER NOT NULL DEFAULT 0,
        peak_g REAL,
        frames_above_4g INTEGER NOT NULL DEFAULT 0,
        frames_above_6g INTEGER NOT NULL DEFAULT 0,
        frames_above_8g INTEGER NOT NULL DEFAULT 0,
        last_t REAL,
        last_telemetry_at TEXT,
        CHECK ((ended_at IS NULL) = (outcome IS NULL))
    )""",
    """CREATE TABLE telemetry (
        run_id INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
        first INTEGER NOT NULL,
        n INTEGER NOT NULL CHECK (n > 0),
        t_min REAL NOT NULL,
        t_max REAL NOT NULL,
        frames BLOB NOT NULL,
        alarms TEXT,
        PRIMARY KEY (run_id, first)
    )""",
)


def default_db_path() -> Path:
    """$XDG_DATA_HOME/centrifuge/console.db, ~/.local/share/... when unset (XDG base directories:
    a relative $XDG_DATA_HOME is invalid and ignored)."""
    base = os.environ.get("XDG_DATA_HOME", "")
    root = Path(base) if os.path.isabs(base) else Path.home() / ".local" / "share"
    return root / "centrifuge" / "console.db"


def connect(
    target: str,
    *,
    uri: bool = False,
    busy_timeout_s: float,
    max_size_bytes: int | None,
    check_same_thread: bool = True,
) -> sqlite3.Connection:
    """A connection in autocommit mode (transactions are explicit, see `transaction`)."""
    conn = sqlite3.connect(
        target,
        uri=uri,
        timeout=busy_timeout_s,
        isolation_level=None,
        check_same_thread=check_same_thread,
    )
    conn.execute("PRAGMA foreign_keys = ON")
    conn.execute("PRAGMA synchronous = NORMAL")
    if max_size_bytes is not None:
        page = conn.execute("PRAGMA page_size").fetchone()[0]
        conn.execute(f"PRAGMA max_page_count = {max(1, math.ceil(max_size_bytes / page))}")
    return conn


@contextmanager
def transaction(conn: sqlite3.Connection) -> Iterator[sqlite3.Connection]:
    """BEGIN IMMEDIATE ... COMMIT, rolled back on any error.

    IMMEDIATE takes the write lock up front: a deferred transaction that reads first and then
    writes gets SQLITE_BUSY at once, without waiting, when another connection writes meanwhile.
    """
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield conn
        conn.execute("COMMIT")
    except BaseException:
        # SQLite may already have rolled back (disk full does); the first error is the one to tell.
        if conn.in_transaction:
            with suppress(sqlite3.Error):
                conn.execute("ROLLBACK")
        raise


def create_or_check(conn: sqlite3.Connection) -> None:
    """Create the schema in an empty database; check the version of an existing one.

    Raises sqlite3.Error when the file cannot be written (read-only), ValueError when it is not a
    console database or a newer program wrote it.
    """
    conn.execute("PRAGMA journal_mode = WAL")
    with transaction(conn):
        tables = {row[0] for row in conn.execute("SELECT name FROM sqlite_schema")}
        if not tables:
            for statement in _TABLES:
                conn.execute(statement)
            conn.execute("INSERT INTO schema_version (version) VALUES (?)", (SCHEMA_VERSION,))
        else:
            check_version(conn)
            # An update that changes nothing proves the file is writable now, not at the first run.
            conn.execute("UPDATE schema_version SET version = version")


def check_version(conn: sqlite3.Connection) -> None:
    """ValueError unless the database holds this program's schema version."""
    try:
        row = conn.execute("SELECT version FROM schema_version").fetchone()
    except sqlite3.DatabaseError as exc:
        raise ValueError(f"not a console database ({exc})") from None
    if row is None:
        raise ValueError("not a console database (no schema version)")
    if row[0] != SCHEMA_VERSION:
        raise ValueError(
            f"schema version {row[0]}, this program reads version {SCHEMA_VERSION}"
            + (" (written by a newer program)" if row[0] > SCHEMA_VERSION else "")
        )
