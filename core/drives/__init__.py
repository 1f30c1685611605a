"""Simulated servo drives: one cascaded axis per joint, stepped every servo period.

The runner calls `Drives.tick(q_cmd, dq_cmd)` once per interpolation period with the set-points
for the end of that period; every axis interpolates them (cubic Hermite), runs its 1 ms cascade
(P position, PI velocity with feed-forwards and anti-windup, first-order current lag, exact rigid
axis), watches its limits, and follows the CiA 402 state machine on commands and faults.
"""

from core.drives._axis import STANDSTILL_FRACTION, AxisDrive, AxisStatus
from core.drives._cia402 import (
    INJECTED_FAULTS,
    DriveCommandRefused,
    DriveState,
    Fault,
    FaultRecord,
    InjectedFault,
)
from core.drives._drives import Drives, DrivesState
from core.drives._motion import LagPlant, StopRamp, hermite

__all__ = [
    "INJECTED_FAULTS",
    "STANDSTILL_FRACTION",
    "AxisDrive",
    "AxisStatus",
    "DriveCommandRefused",
    "DriveState",
    "Drives",
    "DrivesState",
    "Fault",
    "FaultRecord",
    "InjectedFault",
    "LagPlant",
    "StopRamp",
    "hermite",
]
