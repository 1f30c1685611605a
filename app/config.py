"""What a console service is started with (`centrifuge serve` builds it from flags)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from app.auth import Tokens
from core.errors import InvalidInput, Issue
from core.machine import Machine

MAX_UPLOAD_BYTES = 2 * 1024 * 1024
"""Largest profile upload read, bytes (a stored profile is at most 1 000 000 characters; the store
answers anything between with a located 422)."""


@dataclass(frozen=True)
class ServiceConfig:
    """machine: what the console drives; db_path: the SQLite file of profiles and runs.

    time_scale: simulated seconds per wall second (> 1 runs faster, for tests and demos).
    watchdog_s: a run's console may go this long without a heartbeat before the run is aborted.
    view: serve the 3D view (viser, behind /view/).
    ws_batch_s: telemetry WebSocket message interval (20 ms: at most 50 messages a second).
    ws_queue_frames: frames kept per WebSocket client while it is slow (oldest dropped first;
        1000: 5 s at 200 Hz).
    shutdown_grace_s: on shut-down an active run is aborted and given this long to come to rest.
    db_max_bytes: a cap on the database file (at the cap writes fail as on a full disk).
    """

    machine: Machine
    db_path: Path
    tokens: Tokens
    time_scale: float = 1.0
    watchdog_s: float = 3.0
    view: bool = True
    max_upload_bytes: int = MAX_UPLOAD_BYTES
    ws_batch_s: float = 0.02
    ws_queue_frames: int = 1000
    shutdown_grace_s: float = 5.0
    db_max_bytes: int | None = None

    def __post_init__(self) -> None:
        issues = []

        def positive(field: str, value: float, upper: float) -> None:
            if not (isinstance(value, int | float) and math.isfinite(value) and 0 < value <= upper):
                issues.append(Issue(field, value, f"must be a number in (0, {upper:g}]"))

        positive("time_scale", self.time_scale, 100.0)
        positive("watchdog_s", self.watchdog_s, 600.0)
        positive("ws_batch_s", self.ws_batch_s, 1.0)
        positive("shutdown_grace_s", self.shutdown_grace_s, 600.0)
        if not (isinstance(self.ws_queue_frames, int) and 1 <= self.ws_queue_frames <= 8192):
            issues.append(Issue("ws_queue_frames", self.ws_queue_frames, "must be 1 to 8192"))
        if not (isinstance(self.max_upload_bytes, int) and self.max_upload_bytes >= 1024):
            issues.append(Issue("max_upload_bytes", self.max_upload_bytes, "must be >= 1024"))
        if issues:
            raise InvalidInput("service configuration", issues)
