"""Limit checks of a planned trajectory: what the drives would be asked for, against the machine.

Every check reads the samples themselves (q, dq, ddq every 5 ms) and reports each stretch of
samples beyond a limit once, at its worst sample, as a `Violation` that names the segment, the
time, the axis, the quantity, the value and the limit.
"""

from __future__ import annotations

import math

import numpy as np

from core.errors import Violation
from core.trajectory import Trajectory


def segment_jerk(acceleration: np.ndarray, dt: float) -> np.ndarray:
    """The jerk the drives will command between samples: (a[i+1] - a[i]) / dt.

    The drives interpolate each 5 ms segment with the cubic through both ends' positions and
    velocities, whose jerk is constant over the segment and equals this difference when the
    samples are consistent. Sample i carries the jerk of the segment that starts there.
    """
    if len(acceleration) < 2:
        return np.zeros_like(acceleration)
    forward = np.diff(acceleration, axis=0) / dt
    return np.concatenate((forward, forward[-1:]), axis=0)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index ranges where mask is true."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _violations_of(
    trajectory: Trajectory,
    values: np.ndarray,
    over: np.ndarray,
    limit: np.ndarray | float,
    *,
    quantity: str,
    axis: str | None,
    detail: str = "",
    scale: float = 1.0,
) -> list[Violation]:
    """One violation per stretch of samples where `over` is true, at the stretch's worst sample.

    `limit` (scalar or per sample) is the bound crossed there; `scale` converts the engine's
    units to those a person reads (degrees for the gimbal axes).
    """
    out = []
    limits = np.broadcast_to(np.asarray(limit, dtype=float), values.shape)
    for lo, hi in _runs(over):
        worst = lo + int(np.argmax(np.abs(values[lo:hi] - limits[lo:hi])))
        out.append(
            Violation(
                quantity=quantity,
                value=float(values[worst]) * scale,
                limit=float(limits[worst]) * scale,
                t=float(trajectory.t[worst]),
                segment=int(trajectory.segment[worst]),
                axis=axis,
                detail=detail,
            )
        )
    return out


def _beyond(values: np.ndarray, limit: float) -> np.ndarray:
    """|values| above limit, past a rounding tolerance."""
    return np.abs(values) > limit * (1.0 + 1e-9) + 1e-12


def check_limits(trajectory: Trajectory, jerk: np.ndarray) -> list[Violation]:
    """Every axis' position, velocity, acceleration and jerk limit, and the machine's max G."""
    machine = trajectory.machine
    out: list[Violation] = []
    for j, axis in enumerate(machine.axes):
        lim = axis.limits_rad
        scale, unit = (1.0, "rad") if axis.name == "arm" else (180.0 / math.pi, "deg")
        if not axis.continuous:
            q = trajectory.q[:, j]
            over = (q > lim.max + 1e-9) | (q < lim.min - 1e-9)
            bound = np.where(q > lim.max, lim.max, lim.min)
            out += _violations_of(
                trajectory,
                q,
                over,
                bound,
                quantity="position",
                axis=axis.name,
                scale=scale,
                detail="deg",
            )
        for quantity, values, limit, per in (
            ("velocity", trajectory.dq[:, j], lim.vel, "/s"),
            ("acceleration", trajectory.ddq[:, j], lim.acc, "/s^2"),
            ("jerk", jerk[:, j], lim.jerk, "/s^3"),
        ):
            signed = np.copysign(limit, values)
            out += _violations_of(
                trajectory,
                values,
                _beyond(values, limit),
                signed,
                quantity=quantity,
                axis=axis.name,
                scale=scale,
                detail=f"{unit}{per}",
            )
    g = trajectory.g
    out += _violations_of(
        trajectory,
        g,
        g > machine.max_g * (1.0 + 1e-12),
        machine.max_g,
        quantity="G",
        axis=None,
        detail="the machine's max G",
    )
    return out


def check_peaks(trajectory: Trajectory) -> list[Violation]:
    """Where the arm must turn from speeding up to slowing down off the radial curve, exact G has
    no solution: the rising and falling solutions cross with w' of opposite signs (a peak held for
    too short a time, or rates too steep for the curvature at the top)."""
    dw = trajectory.ddq[:, 0]
    # Jumps smaller than the arm's jerk limit times one period are what sampling shows of a
    # smooth turn; larger ones are real.
    step = trajectory.machine.axes[0].limits_rad.jerk * trajectory.dt
    flips = np.flatnonzero((dw[:-1] > 0.0) & (dw[1:] < 0.0) & (dw[:-1] - dw[1:] > step)) + 1
    out = []
    for b in flips:
        out.append(
            Violation(
                quantity="peak",
                value=float(dw[b - 1] - dw[b]),
                limit=0.0,
                t=float(trajectory.t[b]),
                segment=int(trajectory.segment[b]),
                axis="arm",
                detail="the arm acceleration would jump by this many rad/s^2: G falls right "
                "after rising; hold the peak longer or lower the onset and offset rates",
            )
        )
    return out
