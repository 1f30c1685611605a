"""Hold, abort and resume planned from any instant of a run."""

from __future__ import annotations

import numpy as np
import pytest

from core.library import builtin
from core.machine import load_machine
from core.planner import ABORT, HOLD, PROFILE, SPINDOWN, SPINUP, plan
from core.profile import piecewise
from core.replan import brake, descent, held_at_end, remaining, resume, shifted
from core.report import preflight

CFS = load_machine("cfs")
ROR9 = builtin("ror-9g")
PLAN = plan(ROR9, CFS)
TRAJ = PLAN.trajectory
RNG = np.random.default_rng(2026)
INSTANTS = RNG.choice(np.flatnonzero(TRAJ.phase != SPINDOWN)[1:], size=200, replace=False)


def assert_continues(first, second):
    """The second trajectory starts exactly where the first one ends (state and time)."""
    np.testing.assert_allclose(second.t[0], first.t[-1], atol=1e-9)
    np.testing.assert_allclose(second.q[0], first.q[-1], atol=1e-9)
    np.testing.assert_allclose(second.dq[0], first.dq[-1], atol=1e-9)


@pytest.fixture(scope="module")
def aborts():
    out = []
    for k in INSTANTS:
        braked = brake(PLAN, int(k), phase="abort")
        out.append((int(k), braked, descent(CFS, held_at_end(braked), baseline_g=ROR9.baseline_g)))
    return out


def test_abort_from_hundreds_of_instants_of_the_9g_run(aborts):
    report = preflight(PLAN)
    for k, braked, down in aborts:
        g_at_abort = TRAJ.g[k]
        g = np.concatenate((braked.trajectory.g, down.trajectory.g))
        assert g.max() <= g_at_abort + 0.05, f"abort at t = {TRAJ.t[k]:.3f} s"
        assert not braked.violations and not down.violations, TRAJ.t[k]
        np.testing.assert_allclose(braked.trajectory.q[0], TRAJ.q[k], atol=1e-12)
        assert_continues(braked.trajectory, down.trajectory)
        end = down.trajectory
        assert end.dq[-1, 0] == 0.0 and end.ddq[-1, 0] == 0.0, "arm at rest"
        np.testing.assert_allclose(end.felt[-1], [0.0, 0.0, 1.0], atol=1e-9)
        assert end.t[-1] - TRAJ.t[k] <= report.abort_to_rest_s
        phases = set(braked.trajectory.phase.tolist()) | set(end.phase.tolist())
        assert phases <= {ABORT, SPINDOWN}


def test_abort_descends_at_the_abort_rate_and_aligns_the_gondola(aborts):
    for k, _, down in aborts:
        traj = down.trajectory
        aborting = traj.phase == ABORT
        if TRAJ.g[k] < ROR9.baseline_g + 0.5 or aborting.sum() < 3:
            continue
        rate = np.diff(traj.g[aborting]) / traj.dt
        assert rate.min() >= -CFS.abort_offset_rate_g_s * (1 + 1e-6)
        assert traj.g[aborting].max() <= traj.g[0] + 1e-3  # never back up after the brake
        np.testing.assert_allclose(traj.felt[-1, :2], 0.0, atol=1e-9)


def test_hold_keeps_the_current_g():
    """While the arm speeds up, the hold trades tangential for radial force and keeps G; while it
    slows down it can only stop slowing, and G drops by the tangential part it had."""
    for k in INSTANTS[:80]:
        held = brake(PLAN, int(k), phase="hold")
        tail = held.trajectory.g[-round(0.2 / TRAJ.dt) :]
        assert held.steady_tail
        assert np.ptp(tail) < 1e-9
        if TRAJ.ddq[k, 0] >= 0.0:
            assert abs(tail[-1] - TRAJ.g[k]) <= 0.05, TRAJ.t[k]
        else:
            tangential = CFS.a1 * abs(TRAJ.ddq[k, 0]) / 9.80665
            drop = TRAJ.g[k] - np.sqrt(TRAJ.g[k] ** 2 - tangential**2)
            assert -0.05 <= TRAJ.g[k] - tail[-1] <= drop + 0.05, TRAJ.t[k]
        assert set(held.trajectory.phase.tolist()) == {HOLD}
        assert held.trajectory.segment[-1] == TRAJ.segment[k]
        assert not held.violations


def test_resume_finishes_the_profile_from_where_it_was_held():
    pw = PLAN.piecewise
    for t_hold in (PLAN.profile_start + 0.6, PLAN.profile_start + 8.0):
        k = int(np.searchsorted(TRAJ.t, t_hold))
        held = brake(PLAN, k, phase="hold")
        profile_time = TRAJ.t[k] - PLAN.profile_start
        resumed = resume(PLAN, held_at_end(held), profile_time=profile_time)
        assert resumed.feasible, [str(v) for v in resumed.violations]
        assert_continues(held.trajectory, resumed.trajectory)
        traj = resumed.trajectory
        assert traj.dq[-1, 0] == 0.0
        left = pw.duration - profile_time
        flown = resumed.profile_end - resumed.profile_start
        assert abs(flown - left) < 0.1
        inside = traj.phase == PROFILE
        assert traj.g[inside].max() == pytest.approx(ROR9.segments[0].to_g, abs=0.05)


def test_remaining_command_after_a_hold_in_a_ramp_and_in_a_hold():
    pw = piecewise(ROR9, return_rate_g_s=CFS.default_offset_rate_g_s)
    rest = remaining(pw, 0.5, 4.45, rate_g_s=1.0)  # on the 6 G/s ramp, held 0.05 G high
    assert rest.g[0] == 4.45 and rest.g[1] == 9.0
    assert rest.t[1] == pytest.approx((9.0 - 4.45) / 6.0)
    np.testing.assert_allclose(np.diff(rest.t[1:]), np.diff(pw.t[1:]))
    rest = remaining(pw, 10.0, 9.0, rate_g_s=1.0)  # in the 15 s hold at 9 G
    assert rest.t[1] == pytest.approx(pw.t[2] - 10.0)
    assert list(rest.segment) == [1, 2]


def test_a_continuation_can_be_spliced_later():
    held = brake(PLAN, int(INSTANTS[0]), phase="hold")
    down = descent(CFS, held_at_end(held), baseline_g=ROR9.baseline_g)
    later = shifted(down, dt=1.5, arm_angle=0.75)
    np.testing.assert_allclose(later.trajectory.t, down.trajectory.t + 1.5)
    np.testing.assert_allclose(later.trajectory.q[:, 0], down.trajectory.q[:, 0] + 0.75)
    np.testing.assert_array_equal(later.trajectory.q[:, 1:], down.trajectory.q[:, 1:])
    np.testing.assert_allclose(later.trajectory.g, down.trajectory.g)


def test_abort_during_spin_up_spins_down_without_passing_the_baseline():
    spinning = np.flatnonzero(TRAJ.phase == SPINUP)
    k = int(spinning[len(spinning) // 3])
    braked = brake(PLAN, k, phase="abort")
    down = descent(CFS, held_at_end(braked), baseline_g=ROR9.baseline_g)
    g = np.concatenate((braked.trajectory.g, down.trajectory.g))
    assert g.max() < ROR9.baseline_g
    assert not down.violations
