"""Drive simulation speed: one servo step of one axis, and one 5 ms tick of the CFS and SDT.

Run: python benchmarks/bench_drives.py   (prints microseconds; nothing is asserted)

The axes follow a sine at a fraction of their limits in OPERATION_ENABLED, the state the runner
spends a run in (checked at the end of each run). Per-step figures come from
`AxisDrive.servo_step` (explicit set-point and velocity feed-forward, no interpolation); per-tick
figures from `Drives.tick` with the set-points as tuples of floats (validation, Hermite
interpolation, `servo_steps_per_tick` steps per axis, the returned `DrivesState`).
"""

from __future__ import annotations

import math
import platform

from timing import best_of

from core.drives import AxisDrive, Drives, DriveState
from core.machine import Machine, load_machine

Setpoints = list[tuple[tuple[float, ...], tuple[float, ...]]]


def sine_setpoints(machine: Machine, n_ticks: int) -> Setpoints:
    dt, w = machine.interpolation_period_s, 2.0
    out = []
    for k in range(1, n_ticks + 1):
        t = k * dt
        q = tuple(0.2 * math.sin(w * t) for _ in machine.axes)
        dq = tuple(0.2 * w * math.cos(w * t) for _ in machine.axes)
        out.append((q, dq))
    return out


def servo_steps(machine: Machine, index: int, n_steps: int) -> None:
    drive = AxisDrive(
        machine.axes[index],
        servo_period_s=machine.servo_period_s,
        interpolation_period_s=machine.interpolation_period_s,
    )
    drive.enable()
    h, w = machine.servo_period_s, 2.0
    for k in range(n_steps):
        t = k * h
        drive.servo_step(0.2 * math.sin(w * t), 0.2 * w * math.cos(w * t))
    assert drive.state is DriveState.OPERATION_ENABLED, drive.faults


def ticks(machine: Machine, setpoints: Setpoints) -> None:
    drives = Drives(machine)
    drives.enable()
    for q, dq in setpoints:
        drives.tick(q, dq)
    assert drives.status().all_enabled, drives.status().faults


def main() -> None:
    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}")
    n_ticks = 20_000
    n_steps = 100_000
    for kind in ("cfs", "sdt"):
        machine = load_machine(kind)
        setpoints = sine_setpoints(machine, n_ticks)
        for i, axis in enumerate(machine.axes):
            t, _ = best_of(lambda i=i: servo_steps(machine, i, n_steps))  # noqa: B023
            print(f"{kind} {axis.name:5s} one servo step: {t * 1e6 / n_steps:.2f} us")
        t, _ = best_of(lambda: ticks(machine, setpoints))  # noqa: B023
        per_tick = t * 1e6 / n_ticks
        steps = machine.servo_steps_per_tick
        period_us = machine.interpolation_period_s * 1e6
        print(
            f"{kind} tick, {machine.n_axes} axes x {steps} servo steps: {per_tick:.1f} us "
            f"({per_tick / (machine.n_axes * steps):.2f} us per axis-step, "
            f"{per_tick / period_us * 100:.2f} % of the {period_us / 1e3:g} ms period)"
        )


if __name__ == "__main__":
    main()
