"""The pre-flight report's figures against values computed here from the planned samples."""

from __future__ import annotations

import numpy as np
import pytest

from core import kinematics as kin
from core.library import builtin
from core.machine import load_machine
from core.planner import plan
from core.profile import Profile, Table
from core.report import PreflightReport, preflight

CFS = load_machine("cfs")


@pytest.fixture(scope="module")
def ror():
    planned = plan(builtin("ror-9g"), CFS)
    return planned, preflight(planned)


def test_figures_are_those_of_the_samples(ror):
    planned, report = ror
    traj = planned.trajectory
    g = np.linalg.norm(kin.felt_g(CFS, traj.q, traj.dq, traj.ddq), axis=-1)
    assert report.feasible and not report.violations
    assert report.peak_g == pytest.approx(g.max(), abs=1e-12)
    for level in (4, 6, 8):
        assert report.time_above_g_s[str(level)] == pytest.approx(np.sum(g > level) * 0.005)
    assert report.duration_s == pytest.approx(traj.t[-1] - traj.t[0])
    assert report.profile_duration_s == pytest.approx(7.6 / 6 + 15 + 7.6 / 2)
    arm = report.axes[0]
    assert arm.peak_velocity == pytest.approx(np.abs(traj.dq[:, 0]).max())
    assert arm.velocity_share == pytest.approx(arm.peak_velocity / CFS.axes[0].limits_rad.vel)
    assert 0.0 < report.max_g_error <= 0.1
    assert report.max_g_error_away_from_corners < 1e-9
    assert len(report.corners) == 4 and all(c.deviation_g <= 0.1 for c in report.corners)


def test_head_to_feet_difference_at_peak(ror):
    """At 9 G on 8 m the feet, about 1 m further out along the force, feel about 1/8 more."""
    _, report = ror
    assert -1.3 < report.head_to_feet_g_at_peak < -0.9


def test_report_round_trips_through_json_and_reads_as_text(ror):
    _, report = ror
    again = PreflightReport.model_validate_json(report.model_dump_json())
    assert again == report
    text = report.text()
    assert "FEASIBLE" in text and "pitch" in text


def test_an_infeasible_plan_lists_its_violations():
    profile = Profile(
        name="spike",
        baseline_g=1.4,
        segments=[Table(type="table", t_s=[0.0, 1.0, 2.0], g=[1.4, 7.4, 1.4])],
    )
    report = preflight(plan(profile, CFS))
    assert not report.feasible and report.violations
    assert "NOT FEASIBLE" in report.text()
    for v in report.violations:
        assert v.message in report.text()
        assert v.segment in (0, -1)
