"""Replanning from any instant of a run, for the runner's hold, abort and resume.

An abort cannot wait for a planner, so every change of plan starts with a brake that is cheap
enough to compute inside one 5 ms tick (well under a millisecond): the arm's acceleration is
brought to zero along a quintic that starts with the current acceleration, jerk and snap, so the
arm ends on the radial curve of whatever G it then has and holds it. The gondola keeps the wanted
force all the way (the inverse), and the SDT yaw program stops. A hold is exactly that brake with
a steady tail; an abort is the brake followed by `descent`, and `resume` continues the profile from
a held state. Both continuations start from a steady state, so the runner can compute them in the
background while the machine holds, and splice them in at any later tick (`Plan.shifted`).

PHYSICS.md's abort: G back to baseline at the machine's abort rate, never above the G at the abort
instant by more than 0.05 G, gondola aligned with the force (Gy = Gx = 0), then spin-down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from core import kinematics as kin
from core.arm import ArmStop, Tracker, smoothstep, speed_on_curve
from core.checks import check_limits, segment_jerk
from core.errors import Violation
from core.machine import Machine
from core.planner import (
    ABORT,
    DEFAULT_SETTINGS,
    HOLD,
    NO_SEGMENT,
    SPINDOWN,
    TRACK_SHARE,
    Plan,
    PlannerSettings,
    StartState,
    assemble,
    fly,
    g_piece,
    spin_piece,
    yaw_ramp_duration,
)
from core.profile import Piecewise
from core.shaping import DEVIATION_PER_RATE_WIDTH, round_corners
from core.trajectory import Trajectory

STEADY_TAIL_S = 0.25
"""Steady samples after a brake; the runner holds the last one for as long as needed."""


def shifted(plan: Plan, *, dt: float, arm_angle: float) -> Plan:
    """The same plan started `dt` seconds later with the arm `arm_angle` rad further on.

    A continuation computed for a steady state is spliced in later: by then the arm has turned on.
    """
    trajectory = plan.trajectory
    q = trajectory.q.copy()
    q[:, 0] += arm_angle
    moved = replace(trajectory, t=trajectory.t + dt, q=q)
    return replace(
        plan,
        trajectory=moved,
        profile_start=plan.profile_start + dt,
        profile_end=plan.profile_end + dt,
    )


def _arm_derivatives(plan: Plan, k: int) -> tuple[float, float, float, float]:
    """Arm speed, acceleration, jerk and snap at sample k (backward differences: the past only)."""
    traj = plan.trajectory
    dw = traj.ddq[: k + 1, 0]
    dt = traj.dt
    jerk = (dw[-1] - dw[-2]) / dt if len(dw) > 1 else 0.0
    snap = (dw[-1] - 2.0 * dw[-2] + dw[-3]) / dt**2 if len(dw) > 2 else 0.0
    return float(traj.dq[k, 0]), float(dw[-1]), float(jerk), float(snap)


def _force_at(plan: Plan, name: str, k: int) -> float:
    series = plan.extras.get(name)
    return 0.0 if series is None else float(series[k])


class Brake:
    """The brake, one 5 ms sample at a time: what the runner plays the tick after hold or abort.

    The arm stops accelerating (`ArmStop`, the jerk built up in `brake_jerk_rise_s`): for an abort
    as fast as its jerk limit allows, so G rises at most a few hundredths of a G after the
    command; for a hold (`keep_g`) at the constant-G rate where the jerk limit allows it, so the
    arm ends on the radial curve of the G it had. The SDT yaw
    rate goes to zero along a smoothstep. The tangential force then vanishes faster than the pitch
    gimbal can follow, so roll and pitch chase the wanted attitude (the inverse for the wanted
    Gy/Gx) within their limits (`Tracker`), and the force is exact again once they have caught up.
    Costs a few tens of microseconds per sample.
    """

    def __init__(
        self,
        machine: Machine,
        start: StartState,
        *,
        arm_jerk: float,
        gy: float,
        gx: float,
        keep_g: bool,
        settings: PlannerSettings = DEFAULT_SETTINGS,
    ) -> None:
        self.machine = machine
        self.dt = machine.interpolation_period_s
        self.gy, self.gx = gy, gx
        lim = machine.axes[0].limits_rad
        jerk = TRACK_SHARE * lim.jerk
        self.arm = ArmStop(
            start.dq[0],
            start.ddq[0],
            arm_jerk,
            jerk=jerk,
            snap=jerk / settings.brake_jerk_rise_s,
            keep_g=keep_g,
        )
        self.q = list(start.q)
        self.dq = list(start.dq)
        self.ddq = list(start.ddq)
        self.yaw_index = machine.index("yaw") if machine.has_yaw else None
        self.yaw_rate0 = start.dq[self.yaw_index] if self.yaw_index is not None else 0.0
        self.yaw_time = yaw_ramp_duration(machine, self.yaw_rate0) if self.yaw_rate0 else 0.0
        self.elapsed = 0.0
        self.roll_index, self.pitch_index = machine.index("roll"), machine.index("pitch")
        self.trackers = {
            i: Tracker(
                angle=start.q[i],
                rate=start.dq[i],
                acc=start.ddq[i],
                vel_limit=TRACK_SHARE * machine.axes[i].limits_rad.vel,
                acc_limit=TRACK_SHARE * machine.axes[i].limits_rad.acc,
                jerk_limit=TRACK_SHARE * machine.axes[i].limits_rad.jerk,
                pole=settings.brake_track_pole,
            )
            for i in (self.roll_index, self.pitch_index)
        }
        self.target = (start.q[self.roll_index], start.q[self.pitch_index])
        self.target = self._wanted()

    def _wanted(self) -> tuple[float, float]:
        """Roll and pitch for the wanted force at the current arm state and yaw."""
        gx0, gy0 = kin.arm_frame_g(self.machine.a1, self.dq[0], self.ddq[0])
        yaw = self.q[self.yaw_index] if self.yaw_index is not None else 0.0
        roll, pitch = kin.gimbal_angles(gx0, gy0, self.gy, self.gx, yaw=yaw, previous=self.target)
        return float(roll), float(pitch)

    @property
    def steady(self) -> bool:
        """Arm, yaw and gimbals at rest on the wanted attitude: the state can be held as it is."""
        if not self.arm.stopped or self.elapsed < self.yaw_time:
            return False
        return all(
            abs(t.angle - want) < 1e-9 and abs(t.rate) < 1e-9 and abs(t.acc) < 1e-6
            for t, want in zip(self.trackers.values(), self.target, strict=True)
        )

    def step(self) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        """The set-point for the end of the next sample: (q, dq, ddq)."""
        dt = self.dt
        w0, a0 = self.dq[0], self.ddq[0]
        w1, a1 = self.arm.step(dt)
        self.q[0] += 0.5 * (w0 + w1) * dt + dt * dt / 12.0 * (a0 - a1)
        self.dq[0], self.ddq[0] = w1, a1
        self.elapsed += dt
        if self.yaw_index is not None:
            i = self.yaw_index
            r0, ra0 = self.dq[i], self.ddq[i]
            if self.yaw_time:
                s, ds, _ = smoothstep(np.array(self.elapsed / self.yaw_time))
                r1, ra1 = (
                    self.yaw_rate0 * (1.0 - float(s)),
                    -self.yaw_rate0 * float(ds) / self.yaw_time,
                )
            else:
                r1, ra1 = 0.0, 0.0
            self.q[i] += 0.5 * (r0 + r1) * dt + dt * dt / 12.0 * (ra0 - ra1)
            self.dq[i], self.ddq[i] = r1, ra1
        self.target = self._wanted()
        for index, want in zip((self.roll_index, self.pitch_index), self.target, strict=True):
            tracker = self.trackers[index]
            if self.steady:
                angle, rate, acc = want, 0.0, 0.0
            else:
                angle, rate, acc = tracker.step(want, dt)
            self.q[index], self.dq[index], self.ddq[index] = angle, rate, acc
        return tuple(self.q), tuple(self.dq), tuple(self.ddq)


BRAKE_MAX_S = 10.0
"""A brake that has not settled by then is reported (it has not happened on the presets)."""


def brake(
    plan: Plan,
    k: int,
    *,
    phase: Literal["hold", "abort"],
    settings: PlannerSettings = DEFAULT_SETTINGS,
) -> Plan:
    """From sample k of `plan`: the `Brake` played until steady, then a short steady tail.

    The plan ends in a steady state (`steady_tail`); its first sample is sample k itself.
    `extras["force_excursion"]` is the largest |Gy|, |Gx| error on the way (the gimbals' lag).
    """
    machine = plan.machine
    traj = plan.trajectory
    dt = machine.interpolation_period_s
    _, _, arm_jerk, _ = _arm_derivatives(plan, k)
    start = StartState(
        q=tuple(map(float, traj.q[k])),
        dq=tuple(map(float, traj.dq[k])),
        ddq=tuple(map(float, traj.ddq[k])),
    )
    forces = (_force_at(plan, "gy", k), _force_at(plan, "gx", k))
    stepper = Brake(
        machine,
        start,
        arm_jerk=arm_jerk,
        gy=forces[0],
        gx=forces[1],
        keep_g=phase == "hold",
        settings=settings,
    )
    samples = [(start.q, start.dq, start.ddq)]
    tail = round(STEADY_TAIL_S / dt)
    steady_for = 0
    while steady_for < tail and len(samples) * dt < BRAKE_MAX_S:
        samples.append(stepper.step())
        steady_for = steady_for + 1 if stepper.steady else 0
    q, dq, ddq = (np.array([s[i] for s in samples]) for i in range(3))
    n = len(samples)
    code = HOLD if phase == "hold" else ABORT
    trajectory = Trajectory(
        machine=machine,
        t=float(traj.t[k]) + dt * np.arange(n),
        q=q,
        dq=dq,
        ddq=ddq,
        phase=np.full(n, code, dtype=np.int8),
        segment=np.full(n, int(traj.segment[k]) if phase == "hold" else NO_SEGMENT),
        g_cmd=np.full(n, np.nan),
    )
    jerk = segment_jerk(ddq, dt)
    violations = check_limits(trajectory, jerk)
    if not stepper.steady:
        violations.append(
            Violation(
                quantity="brake settling",
                value=BRAKE_MAX_S,
                limit=BRAKE_MAX_S,
                t=float(trajectory.t[-1]),
                segment=NO_SEGMENT,
                detail="s: the gimbals had not reached the wanted attitude",
            )
        )
    felt = trajectory.felt
    excursion = float(
        max(np.max(np.abs(felt[:, 1] - forces[0])), np.max(np.abs(felt[:, 0] - forces[1])))
    )
    return Plan(
        machine=machine,
        trajectory=trajectory,
        violations=tuple(violations),
        command=None,
        profile=plan.profile,
        piecewise=plan.piecewise,
        steady_tail=True,
        extras={
            "jerk": jerk,
            "gy": np.full(n, forces[0]),
            "gx": np.full(n, forces[1]),
            "force_excursion": excursion,
        },
    )


@dataclass(frozen=True)
class Held:
    """A steady state the machine can keep as long as needed: where continuations start.

    The arm turns at a constant speed on the radial curve, the gimbals and the yaw are still; gy,
    gx are the wanted forces being held. `t` is its run time.
    """

    start: StartState
    t: float
    gy: float
    gx: float

    def g(self, machine: Machine) -> float:
        """|G| felt in this state."""
        return float(kin.g_magnitude(machine.a1, self.start.dq[0], 0.0))


def held_at_end(plan: Plan) -> Held:
    """The steady last sample of a brake plan."""
    traj = plan.trajectory
    return Held(
        start=StartState(
            q=tuple(map(float, traj.q[-1])),
            dq=tuple(map(float, traj.dq[-1])),
            ddq=tuple(map(float, traj.ddq[-1])),
        ),
        t=float(traj.t[-1]),
        gy=_force_at(plan, "gy", -1),
        gx=_force_at(plan, "gx", -1),
    )


def descent(
    machine: Machine,
    held: Held,
    *,
    baseline_g: float,
    settings: PlannerSettings = DEFAULT_SETTINGS,
) -> Plan:
    """From a held state: G down to the baseline at the abort rate, the gondola aligned (Gy, Gx
    to 0), idle, spin-down to rest. Its first sample is the held state.

    An abort is not a profile, so its one corner (the plateau turning into the descent) need not
    fit a profile's corner window: where the gimbals cannot follow the take-off, the rounding is
    widened (`DESCENT_WINDOWS_S`) until they can. The widest is used whatever it costs: an abort
    is never refused.
    """
    plan = None
    for window in DESCENT_WINDOWS_S:
        plan = _descent(
            machine,
            held,
            baseline_g=baseline_g,
            settings=replace(settings, corner_window_s=window),
        )
        if not plan.violations:
            break
    assert plan is not None
    return plan


DESCENT_WINDOWS_S = (0.5, 1.0, 2.0, 4.0)


def _descent(machine: Machine, held: Held, *, baseline_g: float, settings: PlannerSettings) -> Plan:
    dt = machine.interpolation_period_s
    start, t0 = held.start, held.t
    g_now = held.g(machine)
    w_now = start.dq[0]
    rate = machine.abort_offset_rate_g_s
    pieces_w, pieces_dw = [np.array([w_now])], [np.array([0.0])]
    t_down = t0
    command = None
    if g_now > baseline_g + 1e-9:
        width = min(
            settings.corner_window_s,
            settings.corner_deviation_share
            * machine.max_corner_deviation_g
            / (DEVIATION_PER_RATE_WIDTH * rate),
        )
        lead = 0.5 * width + dt
        t_down = t0 + lead + (g_now - baseline_g) / rate
        command = round_corners(
            np.array([t0, t0 + lead, t_down]),
            np.array([g_now, g_now, baseline_g]),
            max_deviation=settings.corner_deviation_share * machine.max_corner_deviation_g,
            max_width=settings.corner_window_s,
        )
        span_t = t0 + dt * np.arange(math.ceil((t_down + settings.idle_after_s - t0) / dt) + 1)
        w_span, dw_span, _, _ = g_piece(machine, command, span_t, settings=settings, w_start=w_now)
        pieces_w.append(w_span[1:])
        pieces_dw.append(dw_span[1:])
        w_now = float(speed_on_curve(machine.a1, baseline_g))
    spindown = spin_piece(machine, w_now, 0.0, SPINDOWN, settings)
    w = np.concatenate([*pieces_w, spindown.w])
    dw = np.concatenate([*pieces_dw, spindown.dw])
    t = t0 + dt * np.arange(len(w))
    phase = np.where(t <= t_down + 1e-9, ABORT, SPINDOWN)
    fade, _, _ = smoothstep((t - t0) / settings.force_ramp_s)
    gy = held.gy * (1.0 - fade)
    gx = held.gx * (1.0 - fade)
    trajectory, violations, series = assemble(
        machine,
        t0=t0,
        w=w,
        dw=dw,
        phase=phase,
        segment=np.full(len(w), NO_SEGMENT),
        g_cmd=np.full(len(w), np.nan),
        yaw_rate=np.zeros(len(w)) if machine.has_yaw else None,
        gy=gy,
        gx=gx,
        start=start,
        join_s=settings.force_ramp_s,
    )
    return Plan(
        machine=machine,
        trajectory=trajectory,
        violations=tuple(violations),
        command=command,
        extras={"jerk": series["jerk"], "gy": gy, "gx": gx},
    )


def remaining(pw: Piecewise, profile_time: float, g_now: float, *, rate_g_s: float) -> Piecewise:
    """What is left of the command after `profile_time`, starting from `g_now` (a held G).

    The interval being flown when the hold began is finished at its own rate (a hold interval for
    its remaining time), from g_now; the later knots follow unchanged, shifted in time. Where g_now
    differs from where a hold interval sits, it first goes there at `rate_g_s`.
    """
    i = int(np.clip(np.searchsorted(pw.t, profile_time, side="right") - 1, 0, len(pw.segment) - 1))
    t_i, t_next = float(pw.t[i]), float(pw.t[i + 1])
    g_next = float(pw.g[i + 1])
    slope = (g_next - float(pw.g[i])) / (t_next - t_i)
    times, values, segments = [0.0], [g_now], []
    if slope == 0.0:
        if abs(g_now - g_next) > 1e-9:
            times.append(abs(g_now - g_next) / rate_g_s)
            values.append(g_next)
            segments.append(int(pw.segment[i]))
        left = t_next - max(profile_time, t_i)
        if left > 1e-9:
            times.append(times[-1] + left)
            values.append(g_next)
            segments.append(int(pw.segment[i]))
    elif abs(g_next - g_now) > 1e-9:
        times.append(abs(g_next - g_now) / abs(slope))
        values.append(g_next)
        segments.append(int(pw.segment[i]))
    later_t = pw.t[i + 2 :] - t_next + times[-1]
    t = np.concatenate((times, later_t))
    g = np.concatenate((values, pw.g[i + 2 :]))
    segment = np.concatenate((segments, pw.segment[i + 1 :])).astype(np.int64)
    if len(t) == 1:
        t, g, segment = np.array([0.0, 1e-3]), np.array([g_now, g_now]), pw.segment[-1:].copy()
    gy = np.interp(t - t[0], pw.t - profile_time, pw.gy)
    gx = np.interp(t - t[0], pw.t - profile_time, pw.gx)
    return Piecewise(t=t, g=g, gy=gy, gx=gx, segment=segment)


def resume(
    original: Plan,
    held: Held,
    *,
    profile_time: float,
    settings: PlannerSettings = DEFAULT_SETTINGS,
) -> Plan:
    """Continue the profile of `original` from a held state.

    `profile_time` is the profile's clock (s from its start) when the hold began.
    """
    assert original.piecewise is not None and original.profile is not None
    machine = original.machine
    rest = remaining(
        original.piecewise,
        profile_time,
        held.g(machine),
        rate_g_s=machine.default_offset_rate_g_s,
    )
    return fly(
        machine,
        rest,
        profile=original.profile,
        start=held.start,
        t0=held.t,
        held=True,
        settings=settings,
    )
