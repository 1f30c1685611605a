"""Gondola inverse: round trips over the whole reachable domain, branch continuity, refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from core import kinematics as kin
from core.errors import Unreachable
from core.machine import load_machine
from tests import oracle, paper

CFS = load_machine("cfs")
SDT = load_machine("sdt")

unit = st.floats(-1.0, 1.0, allow_nan=False)


def forward(gx0, gy0, roll, pitch, yaw=0.0):
    """Felt G from the oracle's exact gondola rotation (no engine code): at q1 = 0 the base-frame
    force is (g_vec - a)/g with a = (-a1 w^2, a1 w', 0), i.e. (Gx0, Gy0, -1)."""
    table = oracle.sdt_table() if yaw is not None else oracle.cfs_table()
    q = [0.0, yaw, roll, pitch] if yaw is not None else [0.0, roll, pitch]
    rot = oracle.tip(table, q)[:3, :3]
    return rot.T @ np.array([gx0, gy0, -1.0])


def arm_states(machine):
    arm = machine.axes[0].limits_rad
    return st.tuples(st.floats(0.0, arm.vel), st.floats(-arm.acc, arm.acc))


def wanted(gx0, gy0, u, v, yaw):
    """A request at fractions (u, v) of the reachable ranges: gy = u R, gx = v R'."""
    p1 = math.cos(yaw) * gx0 + math.sin(yaw) * gy0
    t = -math.sin(yaw) * gx0 + math.cos(yaw) * gy0
    reach_y = math.sqrt(1 + p1 * p1)
    gy = u * reach_y
    # b on the b >= 0 roll branch, as a product: R^2 - Gy^2 cancels badly where Gy is near R
    b = math.sqrt(max((reach_y - gy) * (reach_y + gy), 0.0))
    return gy, v * math.hypot(b, t)


@settings(max_examples=3000, deadline=None)
@given(arm=arm_states(CFS), u=unit, v=unit)
def test_cfs_inverse_then_forward_gives_the_wanted_force(arm, u, v):
    gx0, gy0 = kin.arm_frame_g(CFS.a1, *arm)
    gy, gx = wanted(gx0, gy0, u, v, 0.0)
    roll, pitch = kin.gimbal_angles(gx0, gy0, gy, gx)
    felt = forward(gx0, gy0, roll, pitch, yaw=None)
    assert felt[1] == pytest.approx(gy, abs=1e-9)
    assert felt[0] == pytest.approx(gx, abs=1e-9)
    assert felt[2] >= -1e-9
    assert -math.pi <= roll <= math.pi


@settings(max_examples=3000, deadline=None)
@given(arm=arm_states(SDT), yaw=st.floats(-2 * math.pi, 2 * math.pi), u=unit, v=unit)
def test_sdt_inverse_then_forward_gives_the_wanted_force(arm, yaw, u, v):
    gx0, gy0 = kin.arm_frame_g(SDT.a1, *arm)
    gy, gx = wanted(gx0, gy0, u, v, yaw)
    roll, pitch = kin.gimbal_angles(gx0, gy0, gy, gx, yaw=yaw)
    felt = forward(gx0, gy0, roll, pitch, yaw=yaw)
    assert felt[1] == pytest.approx(gy, abs=1e-9)
    assert felt[0] == pytest.approx(gx, abs=1e-9)
    assert felt[2] >= -1e-9


@settings(max_examples=1000, deadline=None)
@given(
    arm=arm_states(SDT),
    yaw=st.floats(-math.pi, math.pi),
    u=unit,
    v=unit,
    prev=st.tuples(st.floats(-6.0, 6.0), st.floats(-6.0, 6.0)),
)
def test_nearest_branch_still_gives_the_force_and_gz_positive(arm, yaw, u, v, prev):
    gx0, gy0 = kin.arm_frame_g(SDT.a1, *arm)
    gy, gx = wanted(gx0, gy0, u, v, yaw)
    roll, pitch = kin.gimbal_angles(gx0, gy0, gy, gx, yaw=yaw, previous=prev)
    felt = forward(gx0, gy0, roll, pitch, yaw=yaw)
    assert felt[1] == pytest.approx(gy, abs=1e-9)
    assert felt[0] == pytest.approx(gx, abs=1e-9)
    assert felt[2] >= -1e-9
    assert abs(roll - prev[0]) <= math.pi + 1e-12
    assert abs(pitch - prev[1]) <= math.pi + 1e-12


@settings(max_examples=500, deadline=None)
@given(arm=arm_states(CFS), u=st.floats(1.0001, 10.0), sign=st.sampled_from([-1.0, 1.0]))
def test_unreachable_lateral_force_is_refused_with_its_range(arm, u, sign):
    gx0, gy0 = kin.arm_frame_g(CFS.a1, *arm)
    reach = math.sqrt(1 + gx0 * gx0)
    with pytest.raises(Unreachable) as err:
        kin.gimbal_angles(gx0, gy0, sign * u * reach, 0.0)
    assert err.value.quantity == "gy"
    assert err.value.wanted == pytest.approx(sign * u * reach)
    assert err.value.reachable == pytest.approx((-reach, reach))


@settings(max_examples=500, deadline=None)
@given(arm=arm_states(SDT), yaw=st.floats(-math.pi, math.pi), u=unit, v=st.floats(1.0001, 10.0))
def test_unreachable_transverse_force_is_refused_with_its_range(arm, yaw, u, v):
    gx0, gy0 = kin.arm_frame_g(SDT.a1, *arm)
    gy, reach = wanted(gx0, gy0, u, 1.0, yaw)
    assume(reach > 1e-6)  # at R' = 0 only Gx = 0 is wanted, and v * 0 is reachable
    with pytest.raises(Unreachable) as err:
        kin.gimbal_angles(gx0, gy0, gy, v * reach, yaw=yaw)
    assert err.value.quantity == "gx"
    assert err.value.reachable == pytest.approx((-reach, reach), rel=1e-9)


def test_array_request_names_the_first_unreachable_sample():
    gx0 = np.array([1.0, 1.0, 1.0])
    with pytest.raises(Unreachable) as err:
        kin.gimbal_angles(gx0, 0 * gx0, np.array([0.0, 2.0, 3.0]), 0.0)
    assert err.value.index == (1,)
    assert err.value.wanted == 2.0


def test_yaw_sweep_never_jumps_by_pi():
    """A full double turn of the SDT gondola at 2 G with Gy = 0.3: roll and pitch stay continuous
    when each step starts from the previous angles."""
    w = (oracle.G**2 * 3 / SDT.a1**2) ** 0.25
    gx0, gy0 = kin.arm_frame_g(SDT.a1, w, 0.4)
    yaws = np.linspace(0.0, 4 * math.pi, 4001)
    prev = kin.gimbal_angles(gx0, gy0, 0.3, 0.0, yaw=0.0)
    rolls, pitches = [], []
    for yaw in yaws:
        prev = kin.gimbal_angles(gx0, gy0, 0.3, 0.0, yaw=yaw, previous=prev)
        rolls.append(prev[0])
        pitches.append(prev[1])
    assert np.max(np.abs(np.diff(rolls))) < 0.01
    assert np.max(np.abs(np.diff(pitches))) < 0.01


# Regression cases where the paper's printed atan2 forms pick the wrong quadrant.


def test_regression_cfs_pitch_eq16_wrong_quadrant_when_gx_exceeds_b():
    """Accelerating arm (Gy0 < 0) and a wanted Gx larger than b: eq. 16 lands on Gx < 0."""
    gx0, gy0, gy, gx = 1.5, -2.0, 0.0, 2.0
    roll = paper.cfs_roll(gx0, gy)
    printed = paper.cfs_g(gx0, gy0, roll, paper.cfs_pitch_from_gx(gx0, gy0, roll, gx))
    assert abs(printed[0] - gx) > 0.1
    roll, pitch = kin.gimbal_angles(gx0, gy0, gy, gx)
    felt = forward(gx0, gy0, roll, pitch, yaw=None)
    assert felt[0] == pytest.approx(gx, abs=1e-12)
    assert felt[2] > 0


def test_regression_sdt_roll_eq28_wrong_half_plane_facing_backwards():
    """Gondola yawed 180 deg (p1 < 0) and Gy > 1: the printed fix only covers Gy < 0."""
    gx0, gy0, yaw, gy = 2.0, 0.0, math.pi, 1.5
    p1 = math.cos(yaw) * gx0 + math.sin(yaw) * gy0
    printed = paper.sdt_g(gx0, gy0, yaw, paper.sdt_roll(p1, gy), 0.0)
    assert abs(printed[1] - gy) > 0.1
    roll, pitch = kin.gimbal_angles(gx0, gy0, gy, 0.0, yaw=yaw)
    felt = forward(gx0, gy0, roll, pitch, yaw=yaw)
    assert felt[1] == pytest.approx(gy, abs=1e-12)
    assert felt[2] > 0


def test_regression_sdt_pitch_eq30_wrong_quadrant_when_gx_exceeds_p2():
    """Gondola yawed 90 deg, radial force along the pilot's x: Gx = 1.5 > p2 = 1."""
    gx0, gy0, yaw, gx = 2.0, 0.0, math.pi / 2, 1.5
    roll = 0.0
    p2 = math.cos(roll)  # s3 = 0
    p3 = math.sin(yaw) * gx0 - math.cos(yaw) * gy0
    printed = paper.sdt_g(gx0, gy0, yaw, roll, paper.sdt_pitch_from_gx(p2, p3, gx))
    assert abs(printed[0] - gx) > 0.1 or printed[2] < 0
    roll, pitch = kin.gimbal_angles(gx0, gy0, 0.0, gx, yaw=yaw)
    felt = forward(gx0, gy0, roll, pitch, yaw=yaw)
    assert felt[0] == pytest.approx(gx, abs=1e-12)
    assert felt[2] > 0
