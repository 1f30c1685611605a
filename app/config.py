"""What a console service is started with (`centrifuge serve` builds it from flags)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from app.auth import Tokens
from core.errors import InvalidInput, Issue
from core.machine import Machine

MAX_QUEUE_FRAMES = 8192
"""Largest WebSocket client queue, frames (app.ws keeps the wall times of twice as many)."""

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
    ws_queue_s: wall-clock seconds of frames kept per WebSocket client while it is slow (oldest
        dropped first), at most MAX_QUEUE_FRAMES frames (2 s of wall time at a time scale of 20).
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
    ws_queue_s: float = 5.0
    shutdown_grace_s: float = 5.0
    db_max_bytes: int | None = None

    @property
    def ws_queue_frames(self) -> int:
        """Frames a WebSocket client's queue holds: `ws_queue_s` of frames at the time scale."""
        rate = self.time_scale / self.machine.interpolation_period_s
        return max(1, min(MAX_QUEUE_FRAMES, round(self.ws_queue_s * rate)))

    def __post_init__(self) -> None:
        issues = []

        def positive(field: str, value: float, upper: float) -> None:
            if not (isinstance(value, int | float) and math.isfinite(value) and 0 < value <= upper):
                issues.append(Issue(field, value, f"must be a number in (0, {upper:g}]"))

        positive("time_scale", self.time_scale, 100.0)
        positive("watchdog_s", self.watchdog_s, 600.0)
        positive("ws_batch_s", self.ws_batch_s, 1.0)
        positive("shutdown_grace_s", self.shutdown_grace_s, 600.0)
        positive("ws_queue_s", self.ws_queue_s, 60.0)
        if not (isinstance(self.max_upload_bytes, int) and self.max_upload_bytes >= 1024):
            issues.append(Issue("max_upload_bytes", self.max_upload_bytes, "must be >= 1024"))
        if issues:
            raise InvalidInput("service configuration", issues)
