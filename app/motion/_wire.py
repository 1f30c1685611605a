"""What the console and the motion process say to each other (pickled over the socket pairs)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from core.machine import Machine

CALLS = frozenset(
    {
        "start", "hold", "resume", "abort", "estop", "reset", "set_alarm",
        "state", "run_info", "position", "timing", "ping", "stop",
    }
)  # fmt: skip
"""What the console may ask of the motion process: the runner's commands and readings, the
loop's timing, a ping (the console is alive), stop."""

SEND_INTERVAL_S = 0.004
"""How often the sender thread ships the outbox: adds at most this much to a frame's delay."""

PING_INTERVAL_S = 0.5
CONSOLE_SILENCE_S = 3.0
"""A console that has not called for this long has stopped: the motion process aborts the run."""


@dataclass(frozen=True)
class Setup:
    """The first message: what to drive and how fast to tick."""

    machine: Machine
    time_scale: float
    alarms: dict[str, str]
    """Alarms the console set before the process started (a read-only database)."""


@dataclass(frozen=True)
class Call:
    id: int
    name: str
    args: tuple = ()
    kwargs: dict | None = None


@dataclass(frozen=True)
class Reply:
    id: int
    outcome: Literal["ok", "refused", "error"]
    value: object = None
    """The result for "ok", the reason for "refused" (RunRefused) and "error"."""


@dataclass(frozen=True)
class LogRecord:
    """A log record of the motion process, logged again by the console under its logger."""

    level: int
    message: str
