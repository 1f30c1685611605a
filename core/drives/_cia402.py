"""CiA 402 (IEC 61800-7-201) vocabulary of the simulated drives: states, faults, fault records.

The state names are the standard's power drive system states. Two of its states are folded away
because nothing here can observe them: "not ready to switch on" (the self-test after power-up, left
at once) and "switched on" (passed through by `enable`, which issues the standard's switch on and
enable operation commands together).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, StrEnum
from typing import Literal


class DriveState(StrEnum):
    """Power drive system state (CiA 402 state machine)."""

    SWITCH_ON_DISABLED = "switch_on_disabled"
    """After power-up and after a fault reset: power stage off, brake holding."""
    READY_TO_SWITCH_ON = "ready_to_switch_on"
    """After `disable`: power stage off, brake holding, ready to be enabled again."""
    OPERATION_ENABLED = "operation_enabled"
    """Following the set-points."""
    QUICK_STOP_ACTIVE = "quick_stop_active"
    """Braking on the quick-stop ramp, then holding the position it stopped at."""
    FAULT_REACTION_ACTIVE = "fault_reaction_active"
    """A fault was detected: braking on the quick-stop ramp."""
    FAULT = "fault"
    """At rest, power stage off, brake holding, until `fault_reset`."""


class Fault(Enum):
    """A drive fault; the value is its error code (CiA 402 object 603Fh, CiA 301 code ranges)."""

    AXIS_FAULT = 0x5000
    """Device hardware (here only ever injected)."""
    OVERSPEED = 0x8400
    """Velocity above max velocity x overspeed factor (velocity controller range)."""
    FOLLOWING_ERROR = 0x8611
    """Position error outside the window for longer than the time-out."""
    POSITION_LIMIT = 0x8612
    """Outside the axis range and moving outwards (position controller: reference limit)."""
    SETPOINT_TIMEOUT = 0x8250
    """No new set-point within the time-out (RPDO time-out)."""

    @property
    def code(self) -> int:
        return self.value


InjectedFault = Literal["axis_fault", "frozen_encoder", "lost_setpoints"]
"""Faults a test can inject into one axis. `axis_fault` faults at once; `frozen_encoder` stops the
position feedback (the following-error monitor then trips); `lost_setpoints` makes the axis miss
every set-point (the set-point time-out then trips). `fault_reset` repairs them."""

INJECTED_FAULTS: tuple[InjectedFault, ...] = ("axis_fault", "frozen_encoder", "lost_setpoints")


@dataclass(frozen=True, slots=True)
class FaultRecord:
    """One latched fault of one axis: when it was detected and what was out of bounds."""

    axis: str
    fault: Fault
    t: float
    """Drive time of detection, s."""
    message: str
    """Names the axis, the value and the limit, in degrees and seconds."""

    @property
    def code(self) -> int:
        return self.fault.code

    def __str__(self) -> str:
        return f"{self.message} (fault {self.fault.code:04X}h at t = {self.t:.3f} s)"


class DriveCommandRefused(RuntimeError):
    """A state-machine command that the axis cannot carry out in its present state."""

    def __init__(self, axis: str, command: str, state: DriveState, reason: str) -> None:
        self.axis = axis
        self.command = command
        self.state = state
        self.reason = reason
        super().__init__(f"{axis}: {command} refused in state {state.value}: {reason}")
