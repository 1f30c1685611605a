"""The telemetry frame: one per 5 ms tick, the single definition every consumer reads.

The runner makes frames; the WebSocket, the store, the 3D view and the CSV export read them. A frame
is a frozen slotted dataclass (cheap to make in the loop); `to_wire` gives the JSON object sent to
clients and `FRAME_SCHEMA` its JSON schema for the OpenAPI description.

Units: s, G (units of g), rad, rad/s, rad/s^2; pilot frame for g and the angular quantities.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pydantic import TypeAdapter

from core.trajectory import Phase

RunState = Literal["idle", "running", "estop", "fault"]


@dataclass(frozen=True, slots=True)
class Frame:
    """What the machine did during one interpolation period (actual values from the drives)."""

    seq: int
    """Tick counter of the loop, never reset while the server runs."""
    t: float
    """Simulated seconds since the run started (0 when idle)."""
    state: RunState
    phase: Phase | None
    """Run phase, None when idle."""
    segment: int
    """Profile segment index, -1 outside the profile."""
    g_cmd: float | None
    """G the profile asks for as written, None outside the profile phase."""
    g: float
    gx: float
    gy: float
    gz: float
    q_cmd: tuple[float, ...]
    """Commanded joint positions, rad."""
    q: tuple[float, ...]
    """Actual joint positions, rad."""
    dq: tuple[float, ...]
    """Actual joint velocities, rad/s."""
    ddq: tuple[float, ...]
    """Actual joint accelerations, rad/s^2."""
    w: tuple[float, float, float]
    """Felt angular velocity, rad/s."""
    coupling: tuple[float, float, float]
    """Cross-coupled angular acceleration, rad/s^2."""
    alarms: tuple[str, ...] = ()
    wall: float = 0.0
    """Unix time at which the loop made the frame, s: how late a consumer sees it."""

    def to_wire(self) -> dict:
        """The frame as a JSON-ready dict (field names as above)."""
        return {
            "seq": self.seq,
            "t": self.t,
            "state": self.state,
            "phase": self.phase,
            "segment": self.segment,
            "g_cmd": self.g_cmd,
            "g": self.g,
            "gx": self.gx,
            "gy": self.gy,
            "gz": self.gz,
            "q_cmd": self.q_cmd,
            "q": self.q,
            "dq": self.dq,
            "ddq": self.ddq,
            "w": self.w,
            "coupling": self.coupling,
            "alarms": self.alarms,
            "wall": self.wall,
        }


FRAME_SCHEMA = TypeAdapter(Frame).json_schema()
