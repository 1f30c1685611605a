"""Time series for the dashboard's plots: a planned run or a recorded one, decimated.

Decimation keeps, of each group of `stride` consecutive samples, the one of highest |G|, so no G
peak disappears from a plot (the store's "peak" pick does the same for recorded runs).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict

from app.store import RunSeries
from core.machine import Machine
from core.trajectory import Trajectory

MAX_POINTS = 2000
RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)


class Series(BaseModel):
    """Samples for plots. t in s from the run start; G in g (felt, pilot frame); the arm in rev/min;
    gondola angles in degrees. g_cmd is null outside the profile phase; yaw_deg only on an SDT."""

    model_config = ConfigDict(frozen=True)

    t: list[float]
    g_cmd: list[float | None]
    g: list[float]
    gx: list[float]
    gy: list[float]
    gz: list[float]
    arm_rpm: list[float]
    roll_deg: list[float]
    pitch_deg: list[float]
    yaw_deg: list[float] | None
    stride: int
    """Each point stands for this many samples (5 ms each)."""


def peak_picks(g: np.ndarray, max_points: int) -> tuple[np.ndarray, int]:
    """Indices of the highest-|G| sample of each group of `stride` samples, and the stride."""
    n = len(g)
    stride = max(1, math.ceil(n / max_points))
    if stride == 1:
        return np.arange(n), 1
    padded = np.full(math.ceil(n / stride) * stride, -np.inf)
    padded[:n] = g
    groups = padded.reshape(-1, stride)
    return np.arange(len(groups)) * stride + np.argmax(groups, axis=1), stride


def _series(
    machine: Machine,
    *,
    t: np.ndarray,
    g_cmd: np.ndarray,
    felt: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    stride: int,
) -> Series:
    def degrees(axis: str) -> list[float]:
        return np.degrees(q[:, machine.index(axis)]).tolist()

    g = np.linalg.norm(felt, axis=-1)
    return Series(
        t=t.tolist(),
        g_cmd=[None if math.isnan(v) else v for v in g_cmd.tolist()],
        g=g.tolist(),
        gx=felt[:, 0].tolist(),
        gy=felt[:, 1].tolist(),
        gz=felt[:, 2].tolist(),
        arm_rpm=(dq[:, 0] * RAD_S_TO_RPM).tolist(),
        roll_deg=degrees("roll"),
        pitch_deg=degrees("pitch"),
        yaw_deg=degrees("yaw") if machine.has_yaw else None,
        stride=stride,
    )


def plan_series(trajectory: Trajectory, *, max_points: int = MAX_POINTS) -> Series:
    """A planned run for plots, at most `max_points` samples."""
    picks, stride = peak_picks(trajectory.g, max_points)
    return _series(
        trajectory.machine,
        t=trajectory.t[picks],
        g_cmd=trajectory.g_cmd[picks],
        felt=trajectory.felt[picks],
        q=trajectory.q[picks],
        dq=trajectory.dq[picks],
        stride=stride,
    )


def recorded_series(series: RunSeries, machine: Machine) -> Series:
    """A recorded run as the store read it back (already decimated there)."""
    return _series(
        machine,
        t=series.t,
        g_cmd=series.g_cmd,
        felt=series.felt,
        q=series.q,
        dq=series.dq,
        stride=series.stride,
    )
