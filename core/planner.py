"""The planner: a G-profile and a machine in, a whole run sampled every 5 ms out.

A run is spin-up from rest to the baseline (jerk-limited arm, gondola aligned), a short idle at
baseline, the profile, a short idle, spin-down to rest. During the G-controlled part the arm speed
gives the rounded command exactly (`core.arm`, `core.shaping`); roll and pitch come from the inverse
for the profile's Gy and Gx (`core.kinematics.gimbal_angles`) and, on the SDT, the yaw program.
Then every limit is checked on the whole run before anything moves: a plan either has no
violations or it is refused with each of them.

The same building blocks make the replans of the runner (`core.replan`): abort and hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from core import kinematics as kin
from core.arm import (
    Settling,
    arm_angle,
    exact_g_speed,
    k_of_g,
    settle_landings,
    smooth_change_duration,
    smoothstep,
    speed_on_curve,
)
from core.checks import check_limits, check_peaks, segment_jerk
from core.errors import Infeasible, InvalidInput, Unreachable, Violation
from core.machine import Machine
from core.profile import Piecewise, Profile, check_against, piecewise
from core.shaping import RoundedCommand, round_corners
from core.trajectory import NO_SEGMENT, PHASES, Trajectory

SPINUP, PROFILE, HOLD, ABORT, ESTOP, SPINDOWN = (PHASES.index(p) for p in PHASES)


@dataclass(frozen=True)
class PlannerSettings:
    """Choices of the planner that are not machine limits."""

    idle_before_s: float = 3.0
    """Baseline idle between spin-up and the profile: the pilot settles, the gimbals reach the
    profile's Gy/Gx, the SDT yaw program starts."""
    idle_after_s: float = 2.0
    spin_tangential_g: float = 0.25
    """Largest tangential G during spin-up and spin-down (comfort, and a gentle gondola)."""
    corner_window_s: float = 0.5
    """A corner's rounding stays inside this window centred on it."""
    corner_deviation_share: float = 0.95
    """Share of the machine's max corner deviation a rounding may use (margin for rounding)."""
    force_ramp_s: float = 1.5
    """Time to bring Gy/Gx from aligned (0) to the profile's values, and back."""
    brake_jerk_rise_s: float = 0.015
    """A brake (hold, abort) builds the arm's full jerk in this time: short, because G keeps
    rising until the arm decelerates (6 G/s is 0.05 G in 8 ms)."""
    brake_track_pole: float = 40.0
    """1/s: how hard the gimbals chase the wanted attitude during a brake (triple pole)."""
    brake_settle_s: float = 0.6
    """Length of a brake plan: long enough for the gimbals to catch up with the wanted attitude."""


DEFAULT_SETTINGS = PlannerSettings()

TRACK_SHARE = 0.95
"""Share of an axis' limits a brake may use (the drives need the rest to follow)."""


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned run and everything known about it before it moves."""

    machine: Machine
    trajectory: Trajectory
    violations: tuple[Violation, ...]
    command: RoundedCommand | None
    """The G command in run time, corners rounded (None for pieces without a profile)."""
    profile: Profile | None = None
    piecewise: Piecewise | None = None
    profile_start: float = math.nan
    """Run time at which the profile starts, s."""
    profile_end: float = math.nan
    steady_tail: bool = False
    """The last sample is a steady state the runner may hold indefinitely (a hold)."""
    extras: dict = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return not self.violations

    def require_feasible(self) -> Plan:
        """This plan, or Infeasible with every violation."""
        if self.violations:
            raise Infeasible(list(self.violations))
        return self


# Building blocks: pieces of arm motion on a common 5 ms grid.


@dataclass
class Piece:
    """Arm samples of one part of a run: speed w and acceleration dw per sample, with labels.

    Pieces are concatenated; each one's first sample follows the previous piece's last one.
    """

    w: np.ndarray
    dw: np.ndarray
    phase: int
    segment: np.ndarray | None = None
    g_cmd: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.w)


def spin_duration(machine: Machine, w_from: float, w_to: float, settings: PlannerSettings) -> float:
    """Duration of a smoothstep arm speed change within the arm's limits and the comfort bound,
    slow enough for the gimbals too.

    Near 1 G a gimbal turns about one radian per G of tangential force, a1 w' / g, so its rate goes
    with the arm's jerk and its acceleration with the arm's snap. Spins use at most half the slower
    gimbal's rate and acceleration that way (the peak snap of the septic smoothstep is 840 dw/T^4).
    """
    arm = machine.axes[0].limits_rad
    gimbals = [machine.axes[machine.index(name)].limits_rad for name in ("roll", "pitch")]
    per_tangential = kin.STANDARD_GRAVITY / machine.a1
    comfort = settings.spin_tangential_g * per_tangential
    jerk = min(arm.jerk, 0.5 * per_tangential * min(g.vel for g in gimbals))
    snap = 0.5 * per_tangential * min(g.acc for g in gimbals)
    dt = machine.interpolation_period_s
    change = abs(w_to - w_from)
    duration = max(
        smooth_change_duration(change, vel=min(arm.acc, comfort), acc=jerk, jerk=math.inf),
        (840.0 * change / snap) ** 0.25,
        10 * dt,
    )
    return math.ceil(duration / dt) * dt


def spin_piece(
    machine: Machine, w_from: float, w_to: float, phase: int, settings: PlannerSettings
) -> Piece:
    """Arm speed from w_from to w_to along a quintic smoothstep (w', w'' zero at both ends).

    Samples exclude the start (the previous piece's last sample) and include the end.
    """
    dt = machine.interpolation_period_s
    duration = spin_duration(machine, w_from, w_to, settings)
    n = round(duration / dt)
    s, ds, _ = smoothstep(np.arange(1, n + 1) / n)
    return Piece(w=w_from + (w_to - w_from) * s, dw=(w_to - w_from) * ds / duration, phase=phase)


def g_piece(
    machine: Machine,
    command: RoundedCommand,
    t: np.ndarray,
    *,
    settings: PlannerSettings,
    w_start: float | None = None,
) -> tuple[np.ndarray, np.ndarray, list[Settling], list[Violation]]:
    """Arm motion for the rounded command at sample times t (s, run time).

    Exact G (`exact_g_speed`), then the arm's landings on plateaus and take-offs from them rounded
    inside their corner windows (`settle_landings`; take-offs are landings in reversed time). The
    arm starts on the radial curve of the command's first value (or at w_start) and ends on that
    of its last. Returns (w, dw, the roundings, a violation for each landing that could not be
    rounded within the corner deviation).
    """
    dt = machine.interpolation_period_s
    g_ref, _, _ = command(t)
    g_mid, _, _ = command(t[:-1] + 0.5 * dt)
    w, dw = exact_g_speed(k_of_g(machine.a1, g_ref), k_of_g(machine.a1, g_mid), dt, w_start=w_start)
    half = 0.5 * settings.corner_window_s
    windows = [(c.t - half, c.t + half) for c in command.corners]
    g_cmd = command.raw(t)
    budget = machine.max_corner_deviation_g * settings.corner_deviation_share
    rounded: list[Settling] = []
    failed: list[float] = []
    # Near a plateau a gimbal turns about g G / a1 rad per rad/s^2 of arm acceleration (the
    # tangential force over G): its acceleration limit bounds the arm's snap, its jerk the next.
    gimbals = [machine.axes[machine.index(name)].limits_rad for name in ("roll", "pitch")]
    per_arm = kin.STANDARD_GRAVITY * float(np.min(g_ref)) / machine.a1
    scales = {
        "snap_scale": per_arm * min(g.acc for g in gimbals),
        "crackle_scale": per_arm * min(g.jerk for g in gimbals),
    }
    # Four kinds of plateau event, each a landing of the arm speeding up seen through a time
    # reversal (t -> -t, w' -> -w') and/or a sign flip (w -> -w, w' -> -w'), which G, a function
    # of w^4 and w'^2, cannot tell apart: landing speeding up, take-off slowing down (reversed),
    # landing slowing down (flipped), take-off speeding up (both).
    for reverse, flip in ((False, False), (True, False), (False, True), (True, True)):
        order = slice(None, None, -1) if reverse else slice(None)
        time_sign = -1.0 if reverse else 1.0
        speed_sign = -1.0 if flip else 1.0
        seen_w, seen_dw, done, missed = settle_landings(
            time_sign * t[order],
            speed_sign * w[order],
            speed_sign * time_sign * dw[order],
            a1=machine.a1,
            g_cmd=g_cmd[order],
            windows=[tuple(sorted((time_sign * lo, time_sign * hi))) for lo, hi in windows],
            max_deviation=budget,
            soft=SOFT_LANDING,
            **scales,
        )
        w, dw = speed_sign * seen_w[order], speed_sign * time_sign * seen_dw[order]
        rounded += [
            Settling(
                start=min(time_sign * x.start, time_sign * x.end),
                end=max(time_sign * x.start, time_sign * x.end),
                deviation=x.deviation,
            )
            for x in done
        ]
        failed += [time_sign * x for x in missed]
    corner_times = np.array([c.t for c in command.corners])
    violations = []
    for x in failed:
        # A landing comes after its corner, a take-off before its corner: measure to the nearest.
        after_corner = float(np.min(np.abs(corner_times - x))) if len(corner_times) else math.nan
        violations.append(
            Violation(
                quantity="settling",
                value=after_corner,
                limit=half,
                t=float(x),
                segment=NO_SEGMENT,
                axis="arm",
                detail="s from the corner to where the arm settles onto (or leaves) this G "
                "plateau without a jerk step; a corner may take only the limit. Lower the onset "
                "or offset rate next to this plateau",
            )
        )
    return w, dw, rounded, violations


SOFT_LANDING = 1e-3
"""rad/s^2: a landing whose last step in exact w' is below this is left as it is (its jerk step is
smaller than the 5 ms samples resolve)."""


def _fade(t: np.ndarray, start: float, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Smoothstep from 0 (before start) to 1 (after start + duration), and its time derivative."""
    if duration <= 0:
        step = (t >= start).astype(float)
        return step, np.zeros_like(t)
    s, ds, _ = smoothstep((t - start) / duration)
    return s, ds / duration


def derivatives(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rate and acceleration of a sampled angle (second-order central differences), and the
    jerk of its interpolation segments."""
    v = np.gradient(x, dt, edge_order=2) if len(x) > 2 else np.zeros_like(x)
    a = np.gradient(v, dt, edge_order=2) if len(x) > 2 else np.zeros_like(x)
    return v, a, segment_jerk(a, dt)


@dataclass(frozen=True)
class StartState:
    """Where a plan starts: joint positions, rates and accelerations (rad, rad/s, rad/s^2)."""

    q: tuple[float, ...]
    dq: tuple[float, ...]
    ddq: tuple[float, ...]

    @staticmethod
    def at_rest(q: tuple[float, ...]) -> StartState:
        zero = (0.0,) * len(q)
        return StartState(q=tuple(q), dq=zero, ddq=zero)


def assemble(
    machine: Machine,
    *,
    t0: float,
    w: np.ndarray,
    dw: np.ndarray,
    phase: np.ndarray,
    segment: np.ndarray,
    g_cmd: np.ndarray,
    yaw_rate: np.ndarray | None,
    gy: np.ndarray,
    gx: np.ndarray,
    start: StartState,
    join_s: float,
) -> tuple[Trajectory, list[Violation], dict]:
    """Joints for every sample from the arm motion, yaw rate and wanted Gy/Gx; then the checks.

    Roll and pitch follow the inverse; any difference between the start state's gimbal angles and
    the inverse at the first sample (a gondola not quite at its aligned rest) is faded out over
    `join_s` seconds. Returns the trajectory, its limit violations and the per-axis series used by
    the report (jerk).
    """
    dt = machine.interpolation_period_s
    n = len(w)
    t = t0 + dt * np.arange(n)
    violations: list[Violation] = []

    q = np.empty((n, machine.n_axes))
    dq = np.empty_like(q)
    ddq = np.empty_like(q)
    q[:, 0] = arm_angle(w, dw, dt, start.q[0])
    dq[:, 0] = w
    ddq[:, 0] = dw

    yaw = np.zeros(n)
    if machine.has_yaw:
        rate = np.zeros(n) if yaw_rate is None else yaw_rate
        rate_dot = np.gradient(rate, dt, edge_order=2) if n > 2 else np.zeros(n)
        yaw = arm_angle(rate, rate_dot, dt, start.q[1])
        yi = machine.index("yaw")
        q[:, yi], dq[:, yi], ddq[:, yi] = yaw, rate, rate_dot

    gx0, gy0 = kin.arm_frame_g(machine.a1, w, dw)
    try:
        roll, pitch = kin.gimbal_angles(gx0, gy0, gy, gx, yaw=yaw)
    except Unreachable as exc:
        i = exc.index[0] if exc.index else 0
        violations.append(
            Violation(
                quantity=exc.quantity,
                value=exc.wanted,
                limit=exc.reachable[1],
                t=float(t[i]),
                segment=int(segment[i]),
                detail=f"reachable range [{exc.reachable[0]:.3f}, {exc.reachable[1]:.3f}] G",
            )
        )
        roll, pitch = kin.gimbal_angles(
            gx0, gy0, np.clip(gy, -np.sqrt(1 + gx0**2), np.sqrt(1 + gx0**2)), 0.0 * gx, yaw=yaw
        )
    roll, pitch = np.unwrap(roll), np.unwrap(pitch)
    fade, _ = _fade(t, t0, join_s)
    ri, pi = machine.index("roll"), machine.index("pitch")
    for index, angle in ((ri, roll), (pi, pitch)):
        offset = start.q[index] - angle[0]
        offset -= 2.0 * math.pi * round(offset / (2.0 * math.pi))
        q[:, index] = angle + offset * (1.0 - fade)

    for j in (ri, pi):
        dq[:, j], ddq[:, j], _ = derivatives(q[:, j], dt)
    # The first sample is the start state itself: the plan continues what the machine does.
    dq[0, 1:] = start.dq[1:]
    ddq[0, 1:] = start.ddq[1:]
    jerk = segment_jerk(ddq, dt)

    trajectory = Trajectory(
        machine=machine,
        t=t,
        q=q,
        dq=dq,
        ddq=ddq,
        phase=phase.astype(np.int8),
        segment=segment.astype(np.int64),
        g_cmd=g_cmd,
    )
    violations += check_limits(trajectory, jerk)
    violations += check_peaks(trajectory)
    return trajectory, violations, {"jerk": jerk}


# The whole run.


def _force_command(
    pw: Piecewise,
    values: np.ndarray,
    *,
    start: float,
    end: float,
    settings: PlannerSettings,
    lead_in: bool,
) -> RoundedCommand:
    """Gy or Gx in run time over the profile, and 0 after it; ramped up from 0 before the profile
    when `lead_in` (from rest), else starting at the profile's value (resuming a hold)."""
    ramp = settings.force_ramp_s
    edge = 0.5 * settings.corner_window_s
    head_t, head_v = ([start - ramp, start - edge], [0.0, values[0]]) if lead_in else ([], [])
    t = np.concatenate((head_t, start + pw.t, [end + edge, end + ramp]))
    v = np.concatenate((head_v, values, [values[-1], 0.0]))
    keep = np.concatenate(([True], np.diff(t) > 0))
    return round_corners(t[keep], v[keep], max_deviation=np.inf, max_width=settings.corner_window_s)


def yaw_ramp_duration(machine: Machine, rate: float) -> float:
    """Time to bring the SDT yaw rate from 0 to `rate` (rad/s) within the yaw axis' limits."""
    yaw = machine.axes[machine.index("yaw")].limits_rad
    return smooth_change_duration(rate, vel=yaw.acc, acc=yaw.jerk, jerk=math.inf)


def plan(
    profile: Profile,
    machine: Machine,
    *,
    start_q: tuple[float, ...] | None = None,
    settings: PlannerSettings = DEFAULT_SETTINGS,
) -> Plan:
    """Plan a whole run of `profile` on `machine` from rest at `start_q` (default: park).

    Raises InvalidInput when the profile breaks the machine's bounds (max G, onset, baseline,
    yaw). Otherwise returns a Plan; `plan.violations` lists every limit the run would break.
    """
    issues = check_against(profile, machine)
    if issues:
        raise InvalidInput(f"profile {profile.name!r} on {machine.name}", issues)
    return fly(
        machine,
        piecewise(profile, return_rate_g_s=machine.default_offset_rate_g_s),
        profile=profile,
        start=StartState.at_rest(machine.park() if start_q is None else tuple(start_q)),
        settings=settings,
    )


def fly(
    machine: Machine,
    pw: Piecewise,
    *,
    profile: Profile,
    start: StartState,
    t0: float = 0.0,
    held: bool = False,
    settings: PlannerSettings = DEFAULT_SETTINGS,
) -> Plan:
    """The run of the commanded G `pw` (profile time) from `start`, then idle and spin-down.

    From rest (held=False): spin-up to the baseline, idle, the profile. From a held plateau
    (held=True, the arm on the radial curve of pw.g[0], gimbals still): a short lead at that G, the
    profile, so a hold resumes where it stopped. `t0` is the run time of `start`.
    """
    dt = machine.interpolation_period_s
    w_base = float(speed_on_curve(machine.a1, profile.baseline_g))
    yaw_rate = math.radians(profile.yaw_rate_deg_s) if machine.has_yaw else 0.0
    ramp_yaw = yaw_ramp_duration(machine, yaw_rate) if yaw_rate else 0.0
    after = max(settings.idle_after_s, ramp_yaw + 0.5, settings.force_ramp_s + 0.5)
    if held:
        spinup = Piece(w=np.zeros(0), dw=np.zeros(0), phase=HOLD)
        before = max(0.5 * settings.corner_window_s, ramp_yaw) + dt
        w_first = start.dq[0]
    else:
        spinup = spin_piece(machine, 0.0, w_base, SPINUP, settings)
        before = max(settings.idle_before_s, ramp_yaw + 0.5, settings.force_ramp_s + 0.5)
        w_first = 0.0
    t_spun = t0 + len(spinup) * dt
    t_start = t0 + dt * math.ceil((t_spun - t0 + before) / dt)
    t_end = t_start + pw.duration
    span_t = t_spun + dt * np.arange(math.ceil((t_end + after - t_spun) / dt) + 1)

    command = round_corners(
        t_start + pw.t,
        pw.g,
        max_deviation=settings.corner_deviation_share * machine.max_corner_deviation_g,
        max_width=settings.corner_window_s,
    )
    w_span, dw_span, settlings, settle_violations = g_piece(
        machine, command, span_t, settings=settings, w_start=start.dq[0] if held else None
    )
    spindown = spin_piece(machine, w_base, 0.0, SPINDOWN, settings)

    # Samples: the start, spin-up, the G-controlled span (its first sample is the spin-up's last,
    # or the start itself when held, so it is dropped), spin-down.
    w = np.concatenate(([w_first], spinup.w, w_span[1:], spindown.w))
    dw = np.concatenate(([0.0], spinup.dw, dw_span[1:], spindown.dw))
    t = t0 + dt * np.arange(len(w))
    in_profile = (t >= t_start - 1e-9) & (t <= t_end + 1e-9)
    lead_phase = HOLD if held else SPINUP
    phase = np.where(t < t_start - 1e-9, lead_phase, np.where(in_profile, PROFILE, SPINDOWN))
    rel = t - t_start
    k = np.clip(np.searchsorted(pw.t, rel, side="right") - 1, 0, len(pw.segment) - 1)
    segment = np.where(in_profile, pw.segment[k], NO_SEGMENT)
    g_cmd = np.where(in_profile, np.interp(rel, pw.t, pw.g), np.nan)

    rate = None
    if machine.has_yaw:
        up, _ = _fade(t, t_start - ramp_yaw, ramp_yaw)
        down, _ = _fade(t, t_end, ramp_yaw)
        rate = yaw_rate * (up - down)
    forces = []
    for values in (pw.gy, pw.gx):
        if np.any(values != 0.0):
            force = _force_command(
                pw, values, start=t_start, end=t_end, settings=settings, lead_in=not held
            )
            forces.append(force(t)[0])
        else:
            forces.append(np.zeros(len(t)))

    trajectory, violations, series = assemble(
        machine,
        t0=t0,
        w=w,
        dw=dw,
        phase=phase,
        segment=segment,
        g_cmd=g_cmd,
        yaw_rate=rate,
        gy=forces[0],
        gx=forces[1],
        start=start,
        join_s=max(t_spun - t0, 0.5 * settings.corner_window_s),
    )
    for v in settle_violations:
        i = min(int(np.searchsorted(trajectory.t, v.t)), len(trajectory) - 1)
        violations.append(replace(v, segment=int(trajectory.segment[i])))
    return Plan(
        machine=machine,
        trajectory=trajectory,
        violations=tuple(violations),
        command=command,
        profile=profile,
        piecewise=pw,
        profile_start=t_start,
        profile_end=t_end,
        extras={
            "jerk": series["jerk"],
            "gy": forces[0],
            "gx": forces[1],
            "settlings": settlings,
        },
    )
