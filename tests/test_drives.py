"""Simulated servo drives against closed forms, the loop's transfer function and the fault rules.

Oracles: polynomial identities for the Hermite interpolation; the matrix exponential and the
closed-form solution of the lag + double integrator for the plant; the continuous-time transfer
function of the P-PI-lag cascade (scipy.signal) for the step response; finite differences for the
stop ramp; and for faults, detection times derived from the windows and time-outs of the presets.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import linalg, signal

from core.drives import (
    STANDSTILL_FRACTION,
    AxisDrive,
    DriveCommandRefused,
    Drives,
    DriveState,
    Fault,
    LagPlant,
    StopRamp,
    hermite,
)
from core.errors import InvalidInput
from core.machine import Axis, Machine, load_machine

CFS = load_machine("cfs")
SDT = load_machine("sdt")
MACHINES = {"cfs": CFS, "sdt": SDT}
H = CFS.servo_period_s
T = CFS.interpolation_period_s
ALL_AXES = [(kind, i) for kind, m in MACHINES.items() for i in range(m.n_axes)]

Motion = Callable[[float], tuple[float, float, float]]
"""t -> (position, velocity, acceleration) of a planned motion."""


# --- reference motions, written independently of the drives ----------------------------------


def jerk_segments(segments: list[tuple[float, float]], p0: float = 0.0) -> Motion:
    """Motion from rest at p0 under piecewise constant jerk [(duration, jerk), ...], then coast."""
    starts = []
    p, v, a = p0, 0.0, 0.0
    for duration, jerk in segments:
        starts.append((p, v, a, jerk, duration))
        d = duration
        p, v, a = (
            p + v * d + a * d**2 / 2 + jerk * d**3 / 6,
            v + a * d + jerk * d**2 / 2,
            a + jerk * d,
        )
    end = (p, v, a)

    def at(t: float) -> tuple[float, float, float]:
        for sp, sv, sa, j, d in starts:
            if t < d:
                return (sp + sv * t + sa * t**2 / 2 + j * t**3 / 6, sv + sa * t + j * t**2 / 2,
                        sa + j * t)  # fmt: skip
            t -= d
        ep, ev, ea = end
        return ep + ev * t + ea * t**2 / 2, ev + ea * t, ea

    return at


def s_curve(v: float, acc: float, jerk: float, p0: float = 0.0) -> Motion:
    """Jerk-limited speed-up from rest to velocity v (> 0) at the given limits, then cruise."""
    if v >= acc * acc / jerk:
        tj = acc / jerk
        return jerk_segments([(tj, jerk), ((v - acc * tj) / acc, 0.0), (tj, -jerk)], p0)
    tj = math.sqrt(v / jerk)
    return jerk_segments([(tj, jerk), (tj, -jerk)], p0)


def min_jerk(p0: float, p1: float, duration: float, start: float = 0.0) -> Motion:
    """Quintic rest-to-rest move (10 s^3 - 15 s^4 + 6 s^5), starting at `start` seconds."""

    def at(t: float) -> tuple[float, float, float]:
        s = min(max((t - start) / duration, 0.0), 1.0)
        d = p1 - p0
        return (p0 + d * (10 * s**3 - 15 * s**4 + 6 * s**5),
                d * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration,
                d * (60 * s - 180 * s**2 + 120 * s**3) / duration**2)  # fmt: skip

    return at


def sequence(*moves: tuple[float, Motion]) -> Motion:
    """Play motions one after another; each (start time, motion) takes over at its start."""

    def at(t: float) -> tuple[float, float, float]:
        current = moves[0][1]
        for start, motion in moves:
            if t >= start:
                current = motion
        return current(t)

    return at


def drive_of(machine: Machine, index: int, position: float = 0.0) -> AxisDrive:
    drive = AxisDrive(
        machine.axes[index],
        servo_period_s=machine.servo_period_s,
        interpolation_period_s=machine.interpolation_period_s,
        position=position,
    )
    drive.enable()
    return drive


def follow(drive: AxisDrive, motion: Motion, duration: float, *, stop_on_fault: bool = False):
    """Feed set-points of `motion` from the drive's present time; statuses after every tick."""
    t0 = drive.t
    out = []
    for _ in range(round(duration / T)):
        p, v, _ = motion(drive.t - t0 + T)
        drive.tick(p, v)
        out.append(drive.status())
        if stop_on_fault and drive.faults:
            break
    return out


def with_drive(axis: Axis, **gains: float) -> Axis:
    return axis.model_copy(update={"drive": axis.drive.model_copy(update=gains)})


def decel(axis: Axis) -> float:
    return math.radians(axis.drive.quick_stop_decel_deg_s2)


# --- closed forms -------------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-50, 50), min_size=4, max_size=4),
    st.floats(1e-3, 1.0),
)
def test_hermite_reproduces_every_cubic(coeffs, duration):
    c = coeffs
    p = lambda s: c[0] + c[1] * s + c[2] * s**2 + c[3] * s**3  # noqa: E731
    v = lambda s: c[1] + 2 * c[2] * s + 3 * c[3] * s**2  # noqa: E731
    got = hermite(p(0.0), v(0.0), p(duration), v(duration), duration)
    scale = 1 + sum(abs(x) for x in c) / duration**3
    np.testing.assert_allclose(got, c, atol=1e-9 * scale, rtol=1e-9)


@pytest.mark.parametrize("lag", [0.001, 0.002, 0.0137])
def test_plant_with_held_command_is_the_closed_form(lag):
    """Constant command: 1000 exact steps land on the closed form at t = 1 s to 1e-12."""
    plant = LagPlant(lag, H)
    p0, v0, a0, u = 0.3, -0.4, -1.2, 3.7
    p, v, a = p0, v0, a0
    for k in range(1, 1001):
        p, v, a = plant.step(p, v, a, u)
        if k % 100 == 0:
            t = k * H
            decay = math.exp(-t / lag)
            assert a == pytest.approx(u + (a0 - u) * decay, abs=1e-12)
            assert v == pytest.approx(v0 + u * t + (a0 - u) * lag * (1 - decay), abs=1e-12)
            assert p == pytest.approx(
                p0 + v0 * t + u * t * t / 2 + (a0 - u) * lag * (t - lag * (1 - decay)), abs=1e-12
            )


def test_plant_step_is_the_exact_zero_order_hold_discretisation():
    """Against the matrix exponential of [p v a u]' with u held, for a random command sequence."""
    lag = 0.001
    a_mat = np.zeros((4, 4))
    a_mat[0, 1] = a_mat[1, 2] = 1.0
    a_mat[2, 2], a_mat[2, 3] = -1.0 / lag, 1.0 / lag
    phi = linalg.expm(a_mat * H)
    plant = LagPlant(lag, H)
    rng = np.random.default_rng(7)
    x = np.array([1.0, 2.0, -3.0, 0.0])
    state = (1.0, 2.0, -3.0)
    for u in rng.uniform(-50, 50, 500):
        x[3] = u
        x = phi @ x
        state = plant.step(*state, float(u))
        np.testing.assert_allclose(state, x[:3], rtol=1e-12, atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(
    v0=st.floats(-10, 10),
    # Subnormal accelerations give ramps of 1e-312 s, too short to differentiate numerically.
    a_ratio=st.floats(-2, 2, allow_subnormal=False),
    dec=st.floats(0.5, 600),
    jerk=st.floats(5, 40_000),
)
def test_stop_ramp_brings_velocity_and_acceleration_to_zero_within_the_limits(
    v0, a_ratio, dec, jerk
):
    a0 = a_ratio * dec
    ramp = StopRamp.plan(v0, a0, decel=dec, jerk=jerk)
    assert min(ramp.t1, ramp.t2, ramp.t3) >= 0
    assert ramp.at(0.0)[:2] == pytest.approx((v0, a0), abs=1e-12)
    ts = np.linspace(0.0, ramp.duration, 2001)
    va = np.array([ramp.at(float(t))[:2] for t in ts])
    scale_v = abs(v0) + a0 * a0 / jerk + 1e-9
    # Ends at rest, approached continuously.
    early = 1e-12 * ramp.duration
    end = ramp.at(ramp.duration - early)
    assert abs(end[0]) <= 1e-8 * scale_v
    assert abs(end[1]) <= 2 * jerk * early + 1e-9 * (abs(a0) + dec)
    assert ramp.at(ramp.duration + 1.0) == (0.0, 0.0, 0.0)
    # Deceleration and jerk limits (an initial acceleration beyond decel is only reduced).
    assert np.max(np.abs(va[:, 1])) <= max(dec, abs(a0)) * (1 + 1e-12)
    if len(ts) > 1 and ramp.duration > 0:
        dt = ts[1] - ts[0]
        jerks = np.diff(va[:, 1]) / dt
        assert np.max(np.abs(jerks)) <= jerk * (1 + 1e-6)
        # The velocity is the integral of the acceleration (trapezoid, exact for linear a).
        integral = v0 + np.concatenate([[0.0], np.cumsum((va[1:, 1] + va[:-1, 1]) / 2 * dt)])
        np.testing.assert_allclose(va[:, 0], integral, atol=1e-9 * scale_v + jerk * dt**2)


@pytest.mark.parametrize("v0", [-3.3, -0.01, 0.2, 5.0])
def test_stop_ramp_duration_from_constant_speed(v0):
    dec, jerk = 1.5, 50.0
    ramp = StopRamp.plan(v0, 0.0, decel=dec, jerk=jerk)
    if abs(v0) >= dec * dec / jerk:
        assert ramp.duration == pytest.approx(abs(v0) / dec + dec / jerk, rel=1e-12)
    else:  # the deceleration peaks below decel: two jerk phases of sqrt(|v0| / jerk)
        assert ramp.duration == pytest.approx(2 * math.sqrt(abs(v0) / jerk), rel=1e-12)


# --- tracking -------------------------------------------------------------------------------


def tracking_error(machine: Machine, index: int, motion: Motion, duration: float) -> float:
    drive = drive_of(machine, index, motion(0.0)[0])
    statuses = follow(drive, motion, duration)
    assert drive.state is DriveState.OPERATION_ENABLED and not drive.faults
    return max(abs(s.following_error) for s in statuses)


@pytest.mark.parametrize(("kind", "index"), ALL_AXES)
def test_feed_forward_tracks_polynomials_and_sines_closely(kind, index):
    """Motions within the axis limits that start at rest with zero acceleration and a jerk step.

    The error scales with that jerk step J over one servo period: cubic and sine stay below
    0.5 J h^3 on every axis, a quintic below 5 J h^3 (its snap is beyond a cubic Hermite). In
    numbers: at most 5.4e-6 rad (0.0003 deg), the CFS pitch cubic at 0.8 x 2e6 deg/s^3; most
    axes 1e-7 rad or less. Without the feed-forwards a P position loop lags by v / Kp instead:
    0.09 rad for the pitch at 0.8 x 400 deg/s.
    """
    machine = MACHINES[kind]
    lim = machine.axes[index].limits_rad
    h3 = H**3
    # Cubic p = c t^3 from rest, jerk 0.8 x the limit, until 80 % of the acceleration or speed.
    jerk = 0.8 * lim.jerk
    t_end = min(0.8 * lim.acc / jerk, math.sqrt(0.8 * lim.vel * 2 / jerk))
    cubic = lambda t: (jerk * t**3 / 6, jerk * t**2 / 2, jerk * t)  # noqa: E731
    assert tracking_error(machine, index, cubic, t_end) < 0.5 * jerk * h3
    # Quintic rest-to-rest move at 80 % of the speed limit (and within acceleration, jerk),
    # at most one radian.
    duration = max(
        1.875 / (0.8 * lim.vel),
        math.sqrt(5.774 / (0.8 * lim.acc)),
        (60 / (0.8 * lim.jerk)) ** (1 / 3),
    )
    travel = min(1.0, 0.8 * lim.vel * duration / 1.875)
    duration = max(duration * travel, (60 * travel / (0.8 * lim.jerk)) ** (1 / 3))
    quintic = min_jerk(0.0, travel, duration)
    assert (
        tracking_error(machine, index, quintic, duration + 0.1) < 5 * 60 * travel / duration**3 * h3
    )
    # Sine about a drift, p = A (w t - sin w t): starts at rest with a = 0; peaks 2 A w, A w^2,
    # A w^3 within 80 % of the limits; one second long (well inside every axis' range).
    w = min(0.5 * lim.acc / lim.vel, math.sqrt(lim.jerk / lim.acc))
    amp = 0.8 * min(lim.vel / (2 * w), lim.acc / w**2, lim.jerk / w**3, 0.5 / w)
    sine = lambda t: (  # noqa: E731
        amp * (w * t - math.sin(w * t)),
        amp * w * (1 - math.cos(w * t)),
        amp * w * w * math.sin(w * t),
    )
    assert tracking_error(machine, index, sine, 1.0) < 0.5 * amp * w**3 * h3


@pytest.mark.parametrize(("kind", "index"), ALL_AXES)
def test_position_step_settles_as_the_cascade_transfer_function(kind, index):
    """No feed-forward, small step (no clamp): the response is the continuous-time closed loop.

    P(s) / R(s) = Kv Kp (s + wi) / (tau s^4 + s^3 + Kv (s + wi)(s + Kp)). The 1 ms sampling
    (held command, delayed feedback) leaves a difference below 4 % of the step, and the 63 %
    rise time is within 1 ms of the closed form and near 1 / Kp (0.9-0.95 / Kp on these gains).
    """
    axis = MACHINES[kind].axes[index]
    g = axis.drive
    kp, kv, wi, lag = (
        g.position_gain_1_s,
        g.velocity_gain_1_s,
        g.velocity_integral_1_s,
        g.current_lag_s,
    )
    den = np.polyadd([lag, 1.0, 0.0, 0.0, 0.0], kv * np.polymul([1.0, wi], [1.0, kp]))
    step = 0.5 * axis.limits_rad.acc * g.acc_headroom / (kp * kv)
    drive = drive_of(MACHINES[kind], index)
    t = np.arange(0, 401) * H
    response = [0.0]
    for _ in range(400):
        drive.servo_step(step)
        response.append(drive.position)
        assert abs(drive.status().acceleration_command) < axis.limits_rad.acc * g.acc_headroom
    response = np.array(response) / step
    _, expected = signal.step(([kv * kp, kv * kp * wi], den), T=t)
    assert np.max(np.abs(response - expected)) < 0.04
    rise = t[np.argmax(response >= 1 - math.exp(-1))]
    rise_expected = t[np.argmax(expected >= 1 - math.exp(-1))]
    assert abs(rise - rise_expected) <= 1.001e-3
    assert 0.85 / kp <= rise <= 1.0 / kp
    assert abs(response[-1] - 1) < 0.01


def test_demands_beyond_the_limits_are_clamped_and_the_integrator_does_not_wind_up():
    """CFS roll, 10 deg step without feed-forward: 0.3 s in saturation.

    The velocity command stays at the speed limit, the acceleration command at the limit x
    headroom. Conditional integration keeps the velocity integrator out of the saturated stretch,
    so the overshoot equals that of the same loop with the integrator disabled (set by the P
    position loop braking at the acceleration limit). A plain integrator would have summed
    Ki * integral of the velocity error over the saturation: compared below.
    """
    # A 10 deg step is far outside the roll's following-error window; this test is about
    # saturation, so the window is opened wide.
    axis = with_drive(CFS.axes[1], following_error_window_deg=45.0)
    lim, g = axis.limits_rad, axis.drive
    a_max = lim.acc * g.acc_headroom
    target = math.radians(10.0)

    def run(ax: Axis) -> tuple[float, float, float, int]:
        drive = AxisDrive(ax, servo_period_s=H, interpolation_period_s=T)
        drive.enable()
        peak, windup, integ, saturated = 0.0, 0.0, 0.0, 0
        for _ in range(1500):
            v_before = drive.velocity
            drive.servo_step(target)
            s = drive.status()
            assert abs(s.velocity_command) <= lim.vel
            assert abs(s.acceleration_command) <= a_max
            assert abs(s.acceleration) <= a_max
            assert abs(s.velocity) <= lim.vel * 1.01
            if abs(s.acceleration_command) == a_max:
                saturated += 1
                windup += (
                    abs(s.velocity_command - v_before)
                    * g.velocity_gain_1_s
                    * (g.velocity_integral_1_s)
                    * H
                )
            peak = max(peak, s.position)
            integ = max(integ, abs(s.integrator))
        assert drive.state is DriveState.OPERATION_ENABLED
        assert drive.position == pytest.approx(target, abs=1e-6)
        return peak - target, windup, integ, saturated

    overshoot, windup, integ, saturated = run(axis)
    overshoot_p, _, _, _ = run(with_drive(axis, velocity_integral_1_s=0.0))
    assert saturated * H > 0.25
    assert abs(overshoot - overshoot_p) < math.radians(0.05)
    assert integ < 0.01 * windup  # the integrator stayed far below a plain one's windup
    assert windup > 5 * a_max

    # An acceleration feed-forward beyond the limit is clamped exactly.
    drive = drive_of(CFS, 2)
    drive.servo_step(0.0, 0.0, 10 * CFS.axes[2].limits_rad.acc)
    assert drive.status().acceleration_command == CFS.axes[2].limits_rad.acc * 1.25


# --- faults ---------------------------------------------------------------------------------


def assert_fault_reaction(drive: AxisDrive, *, ticks: int = 2000):
    """From FAULT_REACTION_ACTIVE: brakes at the quick-stop deceleration to rest, then FAULT
    without any motion; fault_reset and enable bring it back to following set-points."""
    axis = drive.axis
    lim = axis.limits_rad
    dec = decel(axis)
    assert drive.state is DriveState.FAULT_REACTION_ACTIVE
    v0, a0 = drive.velocity, drive.acceleration
    t0 = drive.t
    bound = (abs(v0) + a0 * a0 / lim.jerk) / dec + (dec + abs(a0)) / lim.jerk + 2 * T
    peak = 0.0
    for _ in range(ticks):
        if drive.state is DriveState.FAULT:
            break
        drive.tick(drive.position + 1.0, 10.0)  # set-points are ignored now
        peak = max(peak, abs(drive.acceleration))
        assert drive.state in (DriveState.FAULT_REACTION_ACTIVE, DriveState.FAULT)
    assert drive.state is DriveState.FAULT
    assert drive.t - t0 <= bound
    assert peak <= max(dec, abs(a0)) * 1.01
    if abs(v0) > 2 * dec * dec / lim.jerk:
        assert peak >= 0.99 * dec  # it does brake at the quick-stop deceleration
    rest = drive.position
    for _ in range(100):
        drive.tick(rest + 1.0, 1.0)
    assert drive.position == rest and drive.velocity == 0.0 and drive.acceleration == 0.0
    with pytest.raises(DriveCommandRefused, match="fault_reset"):
        drive.enable()
    drive.fault_reset()
    assert drive.state is DriveState.SWITCH_ON_DISABLED and not drive.faults
    drive.enable()
    assert drive.state is DriveState.OPERATION_ENABLED
    back = min_jerk(rest, rest - math.copysign(0.05, rest), 0.5)
    follow(drive, back, 0.6)
    assert not drive.faults and abs(drive.following_error) < 1e-5


def test_set_point_jump_trips_following_error_after_its_time_out():
    drive = drive_of(CFS, 1)
    g = CFS.axes[1].drive
    jump = math.radians(g.following_error_window_deg + 17.0)
    while not drive.faults:
        drive.servo_step(jump)
    (record,) = drive.faults
    assert record.fault is Fault.FOLLOWING_ERROR and record.code == 0x8611
    # Outside the window from the first step (t = 0): detected once the time-out has passed.
    assert record.t == pytest.approx(g.following_error_timeout_s, abs=1e-9)
    assert record.message.startswith("roll following error ")
    assert record.message.endswith(" deg beyond its 3 deg window for 0.1 s")
    assert float(record.message.split()[3]) > 3.0
    assert_fault_reaction(drive)


def test_set_points_beyond_the_speed_limit_trip_overspeed_on_the_pitch():
    """Set-points accelerating past 400 deg/s (a runner bug): the acceleration feed-forward
    carries the pitch beyond its speed clamp until the overspeed monitor stops it."""
    drive = drive_of(CFS, 2)
    lim = CFS.axes[2].limits_rad
    trip = lim.vel * CFS.axes[2].drive.overspeed_factor
    motion = jerk_segments([(lim.acc / lim.jerk, lim.jerk)])  # then constant acceleration
    before = 0.0
    for status in follow(drive, motion, 0.5, stop_on_fault=True):
        if not status.faults:
            before = status.t
            assert abs(status.velocity) <= trip
    (record,) = drive.faults
    assert record.fault is Fault.OVERSPEED
    assert before < record.t <= before + T  # in the tick where the speed crossed the trip
    assert "beyond its overspeed limit 440 deg/s (1.1 x 400 deg/s)" in record.message
    assert_fault_reaction(drive)


def test_the_other_axes_trip_following_error_on_set_points_beyond_their_speed():
    drive = drive_of(CFS, 1)
    lim = CFS.axes[1].limits_rad
    follow(drive, jerk_segments([(lim.acc / lim.jerk, lim.jerk)]), 1.0, stop_on_fault=True)
    assert [f.fault for f in drive.faults] == [Fault.FOLLOWING_ERROR]
    assert_fault_reaction(drive)


def test_crossing_the_travel_limit_trips_position_limit_and_can_be_driven_back():
    axis = CFS.axes[1]  # roll, -180 .. 180 deg
    start = math.radians(170.0)
    drive = drive_of(CFS, 1, start)
    move = min_jerk(start, math.radians(190.0), 0.4)  # crosses 180 deg at t = 0.2 s
    follow(drive, move, 0.4, stop_on_fault=True)
    (record,) = drive.faults
    assert record.fault is Fault.POSITION_LIMIT
    assert record.t == pytest.approx(0.2, abs=2 * H)
    assert record.message.startswith("roll position 180")
    assert record.message.endswith("deg outside its range -180 .. 180 deg")
    v_fault = drive.velocity
    assert_fault_reaction(drive)  # ends by moving back inwards by 0.05 rad, without a fault
    overtravel = v_fault**2 / (2 * decel(axis))
    assert drive.position > axis.limits_rad.max - 0.05 + 0.5 * overtravel
    # Moving out again trips it again.
    follow(drive, min_jerk(drive.position, math.radians(200), 0.3), 0.3, stop_on_fault=True)
    assert [f.fault for f in drive.faults] == [Fault.POSITION_LIMIT]


def test_continuous_axis_has_no_position_limit():
    drive = drive_of(CFS, 0, 1000.0)
    follow(drive, s_curve(3.3, 4.0, 50.0, 1000.0), 1.5)
    assert not drive.faults and drive.position > 1002.0


def test_missing_set_points_time_out():
    drives = Drives(CFS)
    drives.enable()
    lim = [a.limits_rad for a in CFS.axes]
    moves = [s_curve(0.5 * x.vel, x.acc, x.jerk) for x in lim]
    for k in range(1, 41):
        drives.tick(*zip(*(m(k * T)[:2] for m in moves), strict=True))
    t_last = drives.status().t - T  # start of the tick that brought the last set-point
    while not drives.status().faults:
        state = drives.tick()
        # Until the time-out the axes extrapolate the last set-point at constant speed.
        assert all(abs(e) < 1e-3 for e in state.following_error) or state.faults
    state = drives.status()
    assert [f.fault for f in state.faults] == [Fault.SETPOINT_TIMEOUT] * 3
    timeout = CFS.axes[0].drive.setpoint_timeout_s
    for record in state.faults:
        assert record.t == pytest.approx(t_last + timeout + H, abs=1e-9)
        assert record.message.endswith(
            "set-points missing for 0.016 s, longer than its 0.015 s time-out"
        )
    for drive in drives.axes:
        assert_fault_reaction(drive)


def test_injected_axis_fault_is_immediate():
    drive = drive_of(SDT, 1)  # yaw
    lim = SDT.axes[1].limits_rad
    follow(drive, s_curve(0.8 * lim.vel, lim.acc, lim.jerk), 1.0)
    t = drive.t
    drive.inject("axis_fault")
    (record,) = drive.faults
    assert record.fault is Fault.AXIS_FAULT and record.t == t
    assert record.message == "yaw axis fault (injected)"
    assert_fault_reaction(drive)
    # At rest: the reaction is over within one servo step.
    drive = drive_of(SDT, 3)
    drive.inject("axis_fault")
    drive.tick(0.0, 0.0)
    assert drive.state is DriveState.FAULT and drive.position == 0.0


@pytest.mark.parametrize(("kind", "index"), [("cfs", 1), ("cfs", 2), ("sdt", 2)])
def test_frozen_encoder_is_caught_by_the_following_error_monitor(kind, index):
    """At constant speed v the frozen reading falls behind the set-point by v t: outside the
    window after window / v, fault one time-out later. The real axis runs away meanwhile."""
    machine = MACHINES[kind]
    g, lim = machine.axes[index].drive, machine.axes[index].limits_rad
    v = 0.3 * lim.vel
    motion = s_curve(v, lim.acc, lim.jerk, -2.0)
    drive = drive_of(machine, index, -2.0)
    follow(drive, motion, 0.5)
    t0 = drive.t
    drive.inject("frozen_encoder")
    assert drive.status().injected == ("frozen_encoder",)
    follow(drive, lambda t: motion(t + t0), 1.0, stop_on_fault=True)
    (record,) = drive.faults
    assert record.fault is Fault.FOLLOWING_ERROR
    expected = t0 + math.radians(g.following_error_window_deg) / v + g.following_error_timeout_s
    assert record.t == pytest.approx(expected, abs=2 * H)
    status = drive.status()
    assert status.position_feedback != status.position
    assert_fault_reaction(drive)
    assert drive.status().injected == ()  # fault_reset repaired it


def test_lost_set_points_fault_one_axis_while_the_others_follow():
    drives = Drives(SDT)
    drives.enable()
    moves = [s_curve(0.4 * a.limits_rad.vel, a.limits_rad.acc, a.limits_rad.jerk) for a in SDT.axes]

    def tick() -> None:
        t = drives.status().t + T
        drives.tick(*zip(*(m(t)[:2] for m in moves), strict=True))

    for _ in range(60):
        tick()
    t_inject = drives.status().t
    drives.inject("roll", "lost_setpoints")
    for _ in range(20):
        tick()
    state = drives.status()
    (record,) = state.faults
    assert record.axis == "roll" and record.fault is Fault.SETPOINT_TIMEOUT
    # The last set-point came at the start of the tick before the injection.
    assert record.t == pytest.approx(t_inject - T + SDT.axes[2].drive.setpoint_timeout_s + H)
    roll = SDT.index("roll")
    for i, s in enumerate(state.states):
        assert s is (
            DriveState.FAULT_REACTION_ACTIVE if i == roll else DriveState.OPERATION_ENABLED
        )
    assert max(abs(e) for i, e in enumerate(state.following_error) if i != roll) < 1e-5
    assert_fault_reaction(drives.axes[roll])


# --- quick stop --------------------------------------------------------------------------------


@pytest.mark.parametrize(("kind", "index"), ALL_AXES)
def test_quick_stop_from_speed_is_at_rest_within_its_ramp(kind, index):
    """From 0.9 x max speed: at rest (below the standstill threshold) within v / decel +
    decel / jerk + one tick, braking at the quick-stop deceleration with the jerk limit, then
    holding still in QUICK_STOP_ACTIVE."""
    machine = MACHINES[kind]
    axis = machine.axes[index]
    lim = axis.limits_rad
    dec = decel(axis)
    v = 0.9 * lim.vel
    start = 0.0 if axis.continuous else lim.min + 0.1
    motion = s_curve(v, lim.acc, lim.jerk, start)
    drive = drive_of(machine, index, start)
    follow(drive, motion, v / lim.acc + lim.acc / lim.jerk + 0.2)
    assert drive.velocity == pytest.approx(v, rel=1e-4)
    drive.quick_stop()
    assert drive.state is DriveState.QUICK_STOP_ACTIVE
    t0, a_prev = drive.t, drive.acceleration
    rest_time = (
        v / dec + dec / lim.jerk if v >= dec * dec / lim.jerk else 2 * math.sqrt(v / lim.jerk)
    )
    peak, jerk_peak, at_rest = 0.0, 0.0, None
    for _ in range(round((rest_time + 0.5) / T)):
        drive.tick(drive.position + 1.0, v)  # set-points are ignored
        a = drive.acceleration
        peak = max(peak, abs(a))
        jerk_peak = max(jerk_peak, abs(a - a_prev) / T)
        a_prev = a
        if at_rest is None and abs(drive.velocity) <= STANDSTILL_FRACTION * lim.vel:
            at_rest = drive.t - t0
    assert at_rest is not None and at_rest <= rest_time + T
    assert peak <= dec * 1.01
    assert jerk_peak <= lim.jerk * 1.05  # the velocity correction rides on the planned jerk
    assert drive.state is DriveState.QUICK_STOP_ACTIVE and not drive.faults
    held = drive.position
    for _ in range(100):
        drive.tick(held + 1.0, v)
    assert abs(drive.position - held) < 1e-9 and abs(drive.velocity) < 1e-9
    # Enable from the stopped quick stop returns to following (CiA 402 transition 16).
    drive.enable()
    follow(drive, min_jerk(held, held - 0.05, 0.5), 0.6)
    assert drive.state is DriveState.OPERATION_ENABLED and not drive.faults


def test_quick_stop_of_one_axis_leaves_the_others_following():
    drives = Drives(CFS)
    drives.enable()
    moves = [s_curve(0.5 * a.limits_rad.vel, a.limits_rad.acc, a.limits_rad.jerk) for a in CFS.axes]
    errors = []
    for k in range(1, 401):
        if k == 100:
            drives.quick_stop("pitch")
        state = drives.tick(*zip(*(m(k * T)[:2] for m in moves), strict=True))
        errors.append(state.following_error[:2])
    assert state.states == (
        DriveState.OPERATION_ENABLED,
        DriveState.OPERATION_ENABLED,
        DriveState.QUICK_STOP_ACTIVE,
    )
    assert not state.faults
    assert max(max(abs(e) for e in pair) for pair in errors) < 1e-5
    assert abs(state.dq[2]) < 1e-6


# --- state machine and input ----------------------------------------------------------------


def test_state_machine_commands():
    drives = Drives(SDT)
    pitch = drives.axis("pitch")
    seen = set()

    def quick_stop_is_never_refused() -> None:
        state = pitch.state
        drives.quick_stop()  # every axis, whatever its state
        seen.add(state)
        if state is not DriveState.OPERATION_ENABLED:
            assert pitch.state is state  # stopping or at rest already: nothing changes

    assert drives.status().states == (DriveState.SWITCH_ON_DISABLED,) * 4
    quick_stop_is_never_refused()
    drives.tick([0.5] * 4, [1.0] * 4)  # disabled: the set-points move nothing
    assert drives.status().q == (0.0,) * 4
    drives.enable("pitch")
    assert drives.axis(3) is pitch and pitch.state is DriveState.OPERATION_ENABLED
    follow(pitch, lambda t: (0.5 * t, 0.5, 0.0), 0.2)
    with pytest.raises(DriveCommandRefused, match=r"pitch: disable refused .* quick_stop first"):
        pitch.disable()
    quick_stop_is_never_refused()
    assert pitch.state is DriveState.QUICK_STOP_ACTIVE
    quick_stop_is_never_refused()
    with pytest.raises(DriveCommandRefused, match="still braking"):
        pitch.enable()
    for _ in range(50):
        drives.tick([0.0] * 4, [0.0] * 4)
    pitch.disable()
    assert pitch.state is DriveState.READY_TO_SWITCH_ON and pitch.velocity == 0.0
    quick_stop_is_never_refused()
    pitch.enable()
    held = pitch.position
    follow(pitch, lambda t: (held + 0.5 * t, 0.5, 0.0), 0.1)
    pitch.inject("axis_fault")
    assert pitch.state is DriveState.FAULT_REACTION_ACTIVE
    quick_stop_is_never_refused()
    with pytest.raises(DriveCommandRefused, match="still braking"):
        pitch.fault_reset()
    with pytest.raises(DriveCommandRefused, match="wait for FAULT"):
        pitch.disable()
    for _ in range(20):  # 0.5 rad/s at 26 rad/s^2 and 700 rad/s^3: 54 ms
        drives.tick([0.0] * 4, [0.0] * 4)
    assert pitch.state is DriveState.FAULT
    quick_stop_is_never_refused()
    assert seen == set(DriveState)
    pitch.fault_reset()
    assert pitch.state is DriveState.SWITCH_ON_DISABLED
    pitch.enable()
    assert drives.status().states[3] is DriveState.OPERATION_ENABLED


def test_bad_input_is_refused_and_moves_nothing():
    with pytest.raises(InvalidInput, match=r"q0\[1\] = 3.2.*within -180 .. 180 deg"):
        Drives(CFS, [0.0, 3.2, 0.0])
    with pytest.raises(InvalidInput, match="q0 = 2: must have 3 entries"):
        Drives(CFS, [0.0, 0.0])
    drives = Drives(CFS, [100.0, 0.0, 0.0])  # the arm is continuous
    drives.enable()
    before = drives.status()
    with pytest.raises(InvalidInput, match=r"dq_cmd\[2\] = nan: must be a finite number"):
        drives.tick([100.0, 0.0, 0.0], [0.0, 0.0, math.nan])
    with pytest.raises(InvalidInput, match="dq_cmd: must be 3 numbers"):
        drives.tick([100.0, 0.0, 0.0])
    assert drives.status() == before
    with pytest.raises(InvalidInput, match="axis = 'yaw': must be one of arm, roll, pitch"):
        drives.quick_stop("yaw")
    with pytest.raises(InvalidInput, match=r"axis = 3: must be a joint index 0 \.\. 2"):
        drives.inject(3, "axis_fault")
    with pytest.raises(InvalidInput, match="fault = 'short': must be one of axis_fault"):
        drives.inject(0, "short")  # type: ignore[arg-type]
    assert drives.status() == before


# --- the presets on fast motions ----------------------------------------------------------


def run_machine(machine: Machine, moves: list[Motion], duration: float) -> list[float]:
    drives = Drives(machine, [m(0.0)[0] for m in moves])
    drives.enable()
    worst = [0.0] * machine.n_axes
    for k in range(1, round(duration / T) + 1):
        q, dq = zip(*(m(k * T)[:2] for m in moves), strict=True)
        state = drives.tick(q, dq)
        assert not state.faults, [str(f) for f in state.faults]
        worst = [max(w, abs(e)) for w, e in zip(worst, state.following_error, strict=True)]
    return worst


def test_cfs_follows_a_rapid_onset_at_its_limits():
    """Arm: S-curve to 3.3 rad/s at 4 rad/s^2 and 50 rad/s^3. Roll: 80 deg in 1.4 s
    (107 deg/s, 235 deg/s^2). Pitch: 40 deg in 0.2 s and back (375 deg/s, 5770 deg/s^2,
    300,000 deg/s^3). Following errors found: arm 1e-8 rad, roll 5e-8, pitch 5e-6 (0.0003 deg)."""
    r = math.radians
    moves = [
        s_curve(3.3, 4.0, 50.0),
        min_jerk(0.0, r(80), 1.4, 0.1),
        sequence((0.0, min_jerk(0.0, r(40), 0.2, 0.3)), (0.5, min_jerk(r(40), 0.0, 0.2, 0.6))),
    ]
    worst = run_machine(CFS, moves, 1.6)
    assert worst[0] < 1e-6 and worst[1] < 1e-6 and worst[2] < r(0.001)


def test_sdt_follows_fast_motions_at_its_limits():
    """Arm: S-curve to 3.4 rad/s at 2 rad/s^2 and 10 rad/s^3. Yaw 90 deg in 1.7 s, roll 60 deg
    in 1 s, pitch 40 deg in 0.65 s and back, each near its speed and acceleration limits."""
    r = math.radians
    moves = [
        s_curve(3.4, 2.0, 10.0),
        min_jerk(0.0, r(90), 1.7, 0.1),
        min_jerk(0.0, r(60), 1.0, 0.3),
        sequence((0.0, min_jerk(0.0, r(40), 0.65, 0.2)), (0.9, min_jerk(r(40), 0.0, 0.65, 0.9))),
    ]
    worst = run_machine(SDT, moves, 2.1)
    assert max(worst) < 1e-6
