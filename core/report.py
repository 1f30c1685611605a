"""The pre-flight report: everything an instructor must know about a plan before the arm moves.

Figures come from the planned samples themselves (q, dq, ddq every 5 ms), so the report describes
exactly what the runner will command.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict

from core import kinematics as kin
from core.arm import speed_on_curve
from core.planner import DEFAULT_SETTINGS, PROFILE, Plan, PlannerSettings, spin_duration
from core.replan import DESCENT_WINDOWS_S, brake

G_LEVELS = (4.0, 6.0, 8.0)


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True)


class AxisUse(_Model):
    """An axis' peaks over the run and their share of its limits (1.0 = at the limit)."""

    axis: str
    unit: str
    peak_velocity: float
    peak_acceleration: float
    peak_jerk: float
    velocity_share: float
    acceleration_share: float
    jerk_share: float
    position_min: float
    position_max: float


class CornerReport(_Model):
    """One rounded corner: profile time, change of onset rate, blend width, G it costs."""

    t_s: float
    rate_change_g_s: float
    width_s: float
    deviation_g: float


class ViolationReport(_Model):
    quantity: str
    axis: str | None
    segment: int
    t_s: float
    value: float
    limit: float
    message: str


class PreflightReport(_Model):
    """Feasibility and figures of a planned run (SI units, G in g, angles in degrees)."""

    feasible: bool
    machine: str
    profile: str
    duration_s: float
    """Whole run, rest to rest."""
    profile_duration_s: float
    peak_g: float
    time_above_g_s: dict[str, float]
    """Seconds above 4, 6 and 8 G."""
    max_g_error: float
    """Largest |G - G_cmd| during the profile (corners included)."""
    max_g_error_away_from_corners: float
    """Largest |G - G_cmd| more than half a corner window from every corner."""
    max_gy_error: float
    max_gx_error: float
    corners: list[CornerReport]
    axes: list[AxisUse]
    peak_cross_coupling_deg_s2: float
    head_to_feet_g_at_peak: float
    """|G| at the head minus |G| at the feet, at the instant of peak G."""
    abort_to_rest_s: float
    """Upper bound of the time from an abort anywhere in the run to the arm at rest."""
    violations: list[ViolationReport]

    def text(self) -> str:
        """The report as a person reads it."""
        verdict = "FEASIBLE" if self.feasible else "NOT FEASIBLE"
        lines = [
            f"{self.profile} on {self.machine}: {verdict}",
            f"  duration {self.duration_s:.1f} s (profile {self.profile_duration_s:.1f} s), "
            f"peak G {self.peak_g:.3f}",
            "  time above "
            + ", ".join(f"{k} G: {v:.1f} s" for k, v in self.time_above_g_s.items()),
            f"  max |G - G_cmd| {self.max_g_error:.4f} G (corners), "
            f"{self.max_g_error_away_from_corners:.2e} G away from corners; "
            f"max |Gy error| {self.max_gy_error:.1e} G, |Gx error| {self.max_gx_error:.1e} G",
            f"  {len(self.corners)} corner(s) rounded, worst "
            f"{max((c.deviation_g for c in self.corners), default=0.0):.3f} G",
            f"  peak cross-coupling {self.peak_cross_coupling_deg_s2:.1f} deg/s^2; head-to-feet G "
            f"difference at peak {self.head_to_feet_g_at_peak:.3f} G",
            f"  abort anywhere: arm at rest within {self.abort_to_rest_s:.1f} s",
            "  axis   |  peak vel   (share) |   peak acc   (share) |   peak jerk   (share)",
        ]
        for a in self.axes:
            lines.append(
                f"  {a.axis:6s} | {a.peak_velocity:9.2f} ({a.velocity_share:5.0%}) | "
                f"{a.peak_acceleration:10.1f} ({a.acceleration_share:5.0%}) | "
                f"{a.peak_jerk:11.1f} ({a.jerk_share:5.0%})  [{a.unit}]"
            )
        for v in self.violations:
            lines.append(f"  VIOLATION {v.message}")
        return "\n".join(lines)


def preflight(plan: Plan, *, settings: PlannerSettings = DEFAULT_SETTINGS) -> PreflightReport:
    """The report of a plan made by `core.planner.plan`."""
    machine = plan.machine
    traj = plan.trajectory
    dt = traj.dt
    g = traj.g
    in_profile = traj.phase == PROFILE
    g_error = np.abs(g - traj.g_cmd)[in_profile]
    half = 0.5 * settings.corner_window_s
    away = ~plan.command.near_corner(traj.t, half_window=half)[in_profile] if plan.command else None
    wanted_gy = plan.extras.get("gy", np.zeros(len(traj)))
    wanted_gx = plan.extras.get("gx", np.zeros(len(traj)))
    axes = []
    jerk = plan.extras["jerk"]
    for j, axis in enumerate(machine.axes):
        lim = axis.limits_rad
        scale, unit = (1.0, "rad") if axis.name == "arm" else (180.0 / math.pi, "deg")
        peaks = (
            np.max(np.abs(traj.dq[:, j])),
            np.max(np.abs(traj.ddq[:, j])),
            np.max(np.abs(jerk[:, j])),
        )
        axes.append(
            AxisUse(
                axis=axis.name,
                unit=unit,
                peak_velocity=float(peaks[0] * scale),
                peak_acceleration=float(peaks[1] * scale),
                peak_jerk=float(peaks[2] * scale),
                velocity_share=float(peaks[0] / lim.vel),
                acceleration_share=float(peaks[1] / lim.acc),
                jerk_share=float(peaks[2] / lim.jerk),
                position_min=float(np.min(traj.q[:, j]) * scale),
                position_max=float(np.max(traj.q[:, j]) * scale),
            )
        )
    coupling = kin.cross_coupling(machine, traj.q, traj.dq)
    peak = int(np.argmax(g))
    at_peak = (traj.q[peak], traj.dq[peak], traj.ddq[peak])
    head = kin.body_point_g(machine, *at_peak, machine.body_points_m["head"])
    feet = kin.body_point_g(machine, *at_peak, machine.body_points_m["feet"])
    profile_start = plan.profile_start
    return PreflightReport(
        feasible=plan.feasible,
        machine=machine.name,
        profile=plan.profile.name if plan.profile else "",
        duration_s=traj.duration,
        profile_duration_s=plan.profile_end - profile_start,
        peak_g=float(g[peak]),
        time_above_g_s={f"{level:g}": float(np.sum(g > level) * dt) for level in G_LEVELS},
        max_g_error=float(np.max(g_error, initial=0.0)),
        max_g_error_away_from_corners=float(np.max(g_error[away], initial=0.0))
        if away is not None
        else float(np.max(g_error, initial=0.0)),
        max_gy_error=float(np.max(np.abs(traj.felt[:, 1] - wanted_gy))),
        max_gx_error=float(np.max(np.abs(traj.felt[:, 0] - wanted_gx))),
        corners=[
            CornerReport(
                t_s=c.t - profile_start,
                rate_change_g_s=c.dn,
                width_s=c.width,
                deviation_g=c.deviation,
            )
            for c in (plan.command.corners if plan.command else ())
        ],
        axes=axes,
        peak_cross_coupling_deg_s2=float(np.degrees(np.max(np.linalg.norm(coupling, axis=-1)))),
        head_to_feet_g_at_peak=float(np.linalg.norm(head) - np.linalg.norm(feet)),
        abort_to_rest_s=_abort_bound(plan, peak, settings),
        violations=[
            ViolationReport(
                quantity=v.quantity,
                axis=v.axis,
                segment=v.segment,
                t_s=v.t,
                value=v.value,
                limit=v.limit,
                message=str(v),
            )
            for v in plan.violations
        ],
    )


def _abort_bound(plan: Plan, peak: int, settings: PlannerSettings) -> float:
    """Upper bound of abort-to-rest: the brake from the peak-G instant, the widest descent corner,
    the descent from peak G at the abort rate, the idle and the spin-down."""
    machine = plan.machine
    traj = plan.trajectory
    baseline = plan.profile.baseline_g if plan.profile else 1.0
    braked = brake(plan, min(peak, len(traj) - 2), phase="abort", settings=settings)
    w_base = float(speed_on_curve(machine.a1, baseline))
    return float(
        braked.trajectory.duration
        + 0.5 * DESCENT_WINDOWS_S[-1]
        + 2 * traj.dt
        + max(float(traj.g[peak]) - baseline, 0.0) / machine.abort_offset_rate_g_s
        + settings.idle_after_s
        + spin_duration(machine, w_base, 0.0, settings)
    )
