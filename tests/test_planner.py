"""The planner against independent evidence: the command as written, the machine's limits checked
again here from the samples, the lemniscate closed form, and the paper's own eq. 37."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.special import ellipj

from core import kinematics as kin
from core.arm import exact_g_speed, k_of_g
from core.errors import Infeasible, InvalidInput
from core.library import builtin, builtin_ids
from core.machine import load_machine
from core.planner import PROFILE, plan
from core.profile import Profile, Table, piecewise
from tests import paper

G = 9.80665
CFS = load_machine("cfs")
SDT = load_machine("sdt")
HALF_WINDOW = 0.25  # the issue's 0.5 s windows around corners


def machine_for(profile: Profile):
    return SDT if profile.machine == "sdt" else CFS


def corner_times(profile: Profile, machine) -> np.ndarray:
    """Profile times where the commanded onset rate changes, from the profile's own knots."""
    pw = piecewise(profile, return_rate_g_s=machine.default_offset_rate_g_s)
    slopes = np.concatenate(([0.0], np.diff(pw.g) / np.diff(pw.t), [0.0]))
    return pw.t[np.abs(np.diff(slopes)) > 1e-9]


def assert_flies_the_command(planned, profile, machine):
    """The bars of the planner issue, checked from the samples alone."""
    traj = planned.trajectory
    dt = machine.interpolation_period_s
    assert planned.feasible, [str(v) for v in planned.violations]
    inside = traj.phase == PROFILE
    t_rel = traj.t[inside] - planned.profile_start
    pw = piecewise(profile, return_rate_g_s=machine.default_offset_rate_g_s)
    g_cmd = np.interp(t_rel, pw.t, pw.g)
    felt = kin.felt_g(machine, traj.q, traj.dq, traj.ddq)[inside]
    error = np.abs(np.linalg.norm(felt, axis=-1) - g_cmd)
    corners = corner_times(profile, machine)
    near = np.any(np.abs(t_rel[:, None] - corners[None, :]) <= HALF_WINDOW, axis=1)
    assert np.max(error[~near], initial=0.0) <= 1e-6
    assert np.max(error[near], initial=0.0) <= 0.1
    wanted_gy = np.interp(t_rel, pw.t, pw.gy)
    wanted_gx = np.interp(t_rel, pw.t, pw.gx)
    assert np.max(np.abs(felt[:, 1] - wanted_gy)) <= 1e-6
    assert np.max(np.abs(felt[:, 0] - wanted_gx)) <= 1e-6
    for j, axis in enumerate(machine.axes):
        lim = axis.limits_rad
        q, dq, ddq = traj.q[:, j], traj.dq[:, j], traj.ddq[:, j]
        slack = 1 + 1e-6
        if not axis.continuous:
            assert lim.min - 1e-9 <= q.min() and q.max() <= lim.max + 1e-9, axis.name
        assert np.max(np.abs(dq)) <= lim.vel * slack, axis.name
        assert np.max(np.abs(ddq)) <= lim.acc * slack, axis.name
        jerk = np.diff(ddq) / dt
        assert np.max(np.abs(jerk)) <= lim.jerk * 1.05, axis.name
        # Continuous angles: no sample jumps further than the velocity limit allows.
        assert np.max(np.abs(np.diff(q))) <= lim.vel * dt * slack, axis.name
        # Self-consistent set-points, as the drives will read them.
        np.testing.assert_allclose(np.gradient(q, dt)[1:-1], dq[1:-1], atol=2e-3 * max(lim.vel, 1))
    assert traj.dq[0, 0] == 0.0 and abs(traj.dq[-1, 0]) < 1e-12, "starts and ends at rest"


@pytest.mark.parametrize("profile_id", builtin_ids())
def test_every_builtin_profile_is_flown_exactly(profile_id):
    profile = builtin(profile_id)
    machine = machine_for(profile)
    assert_flies_the_command(plan(profile, machine), profile, machine)


def slowest_rate_bound(*levels: float) -> float:
    """Fastest onset/offset the CFS can settle next to plateaus at these levels: any rate up to
    6 G/s at 3 G and above, 3 G/s below (the arm's lag, PHYSICS.md; refusals tested below)."""
    return 6.0 if min(levels) >= 3.0 else 3.0


def piecewise_tables():
    """Plateaus at 2-9 G held 1-8 s, joined by onsets and offsets of 0.1 G/s up to the bound."""
    step = st.tuples(st.floats(2.0, 9.0), st.floats(0.02, 1.0), st.floats(1.0, 8.0))
    return st.tuples(st.lists(step, min_size=1, max_size=4), st.floats(0.1, 1.0))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(piecewise_tables())
def test_arbitrary_piecewise_tables(table):
    steps, back = table
    t, g = [0.0], [1.4]
    for level, share, hold in steps:
        if abs(level - g[-1]) > 1e-6:
            plateau_before = g[-1] if len(g) > 1 else 9.0  # the baseline is left upward freely
            rate = share * slowest_rate_bound(level, plateau_before)
            t.append(t[-1] + abs(level - g[-1]) / rate)
            g.append(level)
        t.append(t[-1] + hold)
        g.append(level)
    t.append(t[-1] + abs(g[-1] - 1.4) / (back * slowest_rate_bound(g[-1])))
    g.append(1.4)
    profile = Profile(name="table", baseline_g=1.4, segments=[Table(type="table", t_s=t, g=g)])
    assert_flies_the_command(plan(profile, CFS), profile, CFS)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(period=st.floats(4.0, 30.0), amplitude=st.floats(0.5, 7.0), gy=st.floats(-0.5, 0.5))
def test_arbitrary_smooth_tables(period, amplitude, gy):
    """A raised-cosine G bump sampled every 0.1 s, with a lateral force held throughout."""
    t = np.linspace(0.0, period, round(period / 0.1) + 1)
    g = 1.4 + amplitude * (1.0 - np.cos(2.0 * math.pi * t / period)) / 2.0
    profile = Profile(
        name="smooth",
        baseline_g=1.4,
        gy=gy,
        segments=[Table(type="table", t_s=t.tolist(), g=g.tolist())],
    )
    assert_flies_the_command(plan(profile, CFS), profile, CFS)


def test_sdt_yaw_program_stays_within_range_and_keeps_force():
    profile = builtin("sdt-2g-turn")
    planned = plan(profile, SDT)
    yaw = planned.trajectory.q[:, SDT.index("yaw")]
    inside = planned.trajectory.phase == PROFILE
    rate = np.degrees(planned.trajectory.dq[inside, SDT.index("yaw")])
    assert np.allclose(rate[50:-50], profile.yaw_rate_deg_s)
    assert np.degrees(yaw.max()) == pytest.approx(profile.yaw_rate_deg_s * 63.3, abs=3.0)


# The arm solver against closed forms.


def test_lemniscate_spin_up():
    """Constant G from rest: w(t) = sqrt(c) sl(sqrt(c) t), the Jacobi-elliptic solution."""
    a1, g_c, dt = 8.0, 1.4, 0.005
    c = G * math.sqrt(g_c**2 - 1) / a1
    t = np.arange(0.0, 3.0, dt)
    k = np.full(len(t), k_of_g(a1, g_c))
    w, dw = exact_g_speed(k, k[:-1], dt, w_start=0.0)
    sn, _, dn, _ = ellipj(math.sqrt(2.0) * math.sqrt(c) * t, 0.5)
    landing = 1.31103 / math.sqrt(c)
    exact = np.where(t < landing, math.sqrt(c) * sn / dn / math.sqrt(2.0), math.sqrt(c))
    assert np.max(np.abs(w - exact)) <= 1e-6
    assert landing == pytest.approx(1.20, abs=0.005)
    first_on_curve = t[np.argmax(dw == 0.0)]
    assert first_on_curve == pytest.approx(landing, abs=dt)
    np.testing.assert_allclose(kin.g_magnitude(a1, w, dw), g_c, atol=1e-12)


def test_paper_eq37_errs_more_than_the_planner_on_the_same_ramp():
    """1.4 G to 9 G at 6 G/s on 8 m, 5 ms steps, from the radial curve at 1.4 G."""
    a1, dt, n = 8.0, 0.005, 6.0
    t = np.arange(0.0, 7.6 / n + dt / 2, dt)
    g_cmd = np.minimum(1.4 + n * t, 9.0)
    w_start = k_of_g(a1, 1.4) ** 0.25
    w_paper, dw_paper = [w_start], [0.0]
    for g_next in g_cmd[1:]:
        acc = paper.eq37_arm_acceleration(w_paper[-1], g_next * G, a1, dt)
        dw_paper.append(acc)
        w_paper.append(w_paper[-1] + acc * dt)
    paper_error = np.abs(kin.g_magnitude(a1, np.array(w_paper), np.array(dw_paper)) - g_cmd)
    k = k_of_g(a1, g_cmd)
    mid = k_of_g(a1, np.minimum(1.4 + n * (t[:-1] + dt / 2), 9.0))
    w, dw = exact_g_speed(k, mid, dt)
    planner_error = np.abs(kin.g_magnitude(a1, w, dw) - g_cmd)
    assert paper_error.max() > 1e-6  # about 6e-6 G (PHYSICS.md)
    assert planner_error.max() < 1e-12
    assert planner_error.max() < paper_error.max() / 1e3


# Refusals.


@pytest.mark.parametrize(
    ("t_s", "g"),
    [
        ([0.0, 0.1, 3.1, 4.1], [1.4, 2.0, 2.0, 1.4]),  # 6 G/s onto a 2 G plateau
        ([0.0, 2.2, 5.2, 5.42], [1.4, 2.5, 2.5, 1.4]),  # 5 G/s off a 2.5 G plateau
    ],
)
def test_fast_rate_next_to_a_low_plateau_is_refused_with_its_reason(t_s, g):
    """The arm cannot settle onto (or leave) so low a plateau within a corner's 0.25 s."""
    profile = Profile(
        name="low plateau",
        baseline_g=1.4,
        segments=[Table(type="table", t_s=t_s, g=g)],
    )
    planned = plan(profile, CFS)
    assert not planned.feasible
    settling = [v for v in planned.violations if v.quantity == "settling"]
    assert settling and settling[0].segment == 0
    assert settling[0].value > settling[0].limit == HALF_WINDOW
    with pytest.raises(Infeasible) as err:
        planned.require_feasible()
    assert "settling" in str(err.value) and "segment 0" in str(err.value)


def test_a_peak_without_hold_is_refused():
    profile = Profile(
        name="spike",
        baseline_g=1.4,
        segments=[Table(type="table", t_s=[0.0, 1.0, 2.0], g=[1.4, 7.4, 1.4])],
    )
    planned = plan(profile, CFS)
    assert not planned.feasible
    assert any(v.axis == "arm" for v in planned.violations)


def test_a_profile_beyond_the_machine_is_invalid_before_planning():
    profile = Profile(
        name="too much",
        baseline_g=1.4,
        segments=[
            {"type": "ramp", "to_g": 12.0, "rate_g_s": 7.0},
            {"type": "hold", "duration_s": 1},
        ],
    )
    with pytest.raises(InvalidInput) as err:
        plan(profile, CFS)
    fields = {i.field for i in err.value.issues}
    assert "segments[0].to_g" in fields and "segments[0].rate_g_s" in fields


def test_unreachable_lateral_force_is_a_located_violation():
    profile = Profile(
        name="sideways",
        baseline_g=1.4,
        gy=2.0,
        segments=[{"type": "hold", "duration_s": 5.0}],
    )
    planned = plan(profile, CFS)
    gy = [v for v in planned.violations if v.quantity == "gy"]
    # Found while the lateral force ramps in toward the profile's 2 G: at 1.4 G the reach is
    # sqrt(1 + Gx0^2) = 1.4 exactly.
    assert gy and gy[0].value > gy[0].limit
    assert gy[0].limit == pytest.approx(math.sqrt(1 + ((1.4**2 - 1) ** 0.5) ** 2), abs=1e-6)
    assert "reachable range" in str(gy[0])
