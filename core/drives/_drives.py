"""All axes of one machine, ticked together every interpolation period by the runner."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Real

from core.drives._axis import AxisDrive
from core.drives._cia402 import DriveState, FaultRecord, InjectedFault
from core.errors import InvalidInput, Issue
from core.machine import AxisName, Machine


@dataclass(frozen=True, slots=True)
class DrivesState:
    """What the drives did by the end of a tick. Joint order; rad, rad/s, rad/s^2; t in s."""

    t: float
    """Drive time since the `Drives` were made."""
    q: tuple[float, ...]
    dq: tuple[float, ...]
    ddq: tuple[float, ...]
    following_error: tuple[float, ...]
    states: tuple[DriveState, ...]
    faults: tuple[FaultRecord, ...]
    """Every latched fault of every axis, in axis order."""

    @property
    def all_enabled(self) -> bool:
        return all(s is DriveState.OPERATION_ENABLED for s in self.states)

    @property
    def faulted(self) -> bool:
        return bool(self.faults)


class Drives:
    """One `AxisDrive` per joint of `machine`, starting at `q0` (rad, default the park pose).

    Every axis starts in SWITCH_ON_DISABLED; `enable()` them before the first set-point. Per-axis
    commands take the joint index or the axis name; None means every axis.
    """

    def __init__(self, machine: Machine, q0: Sequence[float] | None = None) -> None:
        q0 = machine.park() if q0 is None else tuple(q0)
        issues = _check_vector("q0", q0, machine.n_axes)
        for i, (axis, q) in enumerate(zip(machine.axes, q0, strict=False)):
            lim = axis.limits_rad
            if math.isfinite(q) and not lim.min <= q <= lim.max:
                issues.append(
                    Issue(
                        f"q0[{i}]",
                        q,
                        f"{axis.name} must start within {axis.min_deg:g} .. {axis.max_deg:g} deg "
                        f"({lim.min:.6g} .. {lim.max:.6g} rad)",
                    )
                )
        if issues:
            raise InvalidInput("drives", issues)
        self.machine = machine
        self.axes: tuple[AxisDrive, ...] = tuple(
            AxisDrive(
                axis,
                servo_period_s=machine.servo_period_s,
                interpolation_period_s=machine.interpolation_period_s,
                position=float(q),
            )
            for axis, q in zip(machine.axes, q0, strict=True)
        )

    def tick(
        self, q_cmd: Sequence[float] | None = None, dq_cmd: Sequence[float] | None = None
    ) -> DrivesState:
        """Run one interpolation period (`servo_steps_per_tick` servo steps) of every axis.

        q_cmd, dq_cmd: the set-points for the END of this period, rad and rad/s, joint order; both
        None for a period without set-points (the axes extrapolate, then time out). Bad input
        raises InvalidInput and moves nothing.
        """
        axes = self.axes
        if q_cmd is None and dq_cmd is None:
            for drive in axes:
                drive.tick(None, None)
            return self.status()
        n = len(axes)
        issues = _check_vector("q_cmd", q_cmd, n) + _check_vector("dq_cmd", dq_cmd, n)
        if issues:
            raise InvalidInput("set-point", issues)
        for drive, q, dq in zip(axes, q_cmd, dq_cmd, strict=True):  # type: ignore[arg-type]
            drive.tick(float(q), float(dq))
        return self.status()

    def status(self) -> DrivesState:
        """The present state without stepping."""
        axes = self.axes
        return DrivesState(
            t=axes[0].t,
            q=tuple(d.position for d in axes),
            dq=tuple(d.velocity for d in axes),
            ddq=tuple(d.acceleration for d in axes),
            following_error=tuple(d.following_error for d in axes),
            states=tuple(d.state for d in axes),
            faults=tuple(f for d in axes for f in d.faults),
        )

    def axis(self, axis: int | AxisName) -> AxisDrive:
        """The drive of one joint, by index or name."""
        if isinstance(axis, str):
            names = self.machine.axis_names
            if axis not in names:
                raise InvalidInput(
                    "drives", [Issue("axis", axis, f"must be one of {', '.join(names)}")]
                )
            return self.axes[names.index(axis)]
        if not 0 <= axis < len(self.axes):
            raise InvalidInput(
                "drives", [Issue("axis", axis, f"must be a joint index 0 .. {len(self.axes) - 1}")]
            )
        return self.axes[axis]

    def _selected(self, axis: int | AxisName | None) -> tuple[AxisDrive, ...]:
        return self.axes if axis is None else (self.axis(axis),)

    def enable(self, axis: int | AxisName | None = None) -> None:
        for drive in self._selected(axis):
            drive.enable()

    def disable(self, axis: int | AxisName | None = None) -> None:
        for drive in self._selected(axis):
            drive.disable()

    def quick_stop(self, axis: int | AxisName | None = None) -> None:
        """The E-stop reaction of one axis or (None) all; never refused."""
        for drive in self._selected(axis):
            drive.quick_stop()

    def fault_reset(self, axis: int | AxisName | None = None) -> None:
        for drive in self._selected(axis):
            drive.fault_reset()

    def inject(self, axis: int | AxisName, fault: InjectedFault) -> None:
        self.axis(axis).inject(fault)


def _check_vector(name: str, values: Sequence[float] | None, n: int) -> list[Issue]:
    if values is None:
        return [Issue(name, None, f"must be {n} numbers (one per joint), got none")]
    if len(values) != n:
        return [Issue(name, len(values), f"must have {n} entries, one per joint")]
    return [
        Issue(f"{name}[{i}]", v, "must be a finite number")
        for i, v in enumerate(values)
        if not (isinstance(v, Real) and math.isfinite(v))
    ]
