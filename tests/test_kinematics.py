"""Kinematics against the independent oracle (generic DH product + finite differences)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core import kinematics as kin
from core.machine import load_machine
from tests import oracle, paper

CFS = load_machine("cfs")
SDT = load_machine("sdt")
MACHINES = {"cfs": (CFS, oracle.cfs_table()), "sdt": (SDT, oracle.sdt_table())}


def random_states(machine, n, seed):
    """Joint states spread over each axis' full range, velocity and acceleration limits."""
    rng = np.random.default_rng(seed)
    lo = np.array([a.limits_rad.min if not a.continuous else -math.pi for a in machine.axes])
    hi = np.array([a.limits_rad.max if not a.continuous else math.pi for a in machine.axes])
    vel = np.array([a.limits_rad.vel for a in machine.axes])
    acc = np.array([a.limits_rad.acc for a in machine.axes])
    q = rng.uniform(lo, hi, (n, machine.n_axes))
    dq = rng.uniform(-vel, vel, (n, machine.n_axes))
    ddq = rng.uniform(-acc, acc, (n, machine.n_axes))
    return q, dq, ddq


@pytest.mark.parametrize("kind", ["cfs", "sdt"])
def test_preset_dh_tables_are_physics_md(kind):
    machine, table = MACHINES[kind]
    for row, (offset, d, a, alpha) in zip(machine.dh, table, strict=True):
        assert math.radians(row.theta_offset_deg) == pytest.approx(offset, abs=1e-15)
        assert row.d_m == pytest.approx(d, abs=1e-15)
        assert row.a_m == pytest.approx(a, abs=1e-15)
        assert math.radians(row.alpha_deg) == pytest.approx(alpha, abs=1e-15)


@pytest.mark.parametrize("kind", ["cfs", "sdt"])
def test_link_frames_equal_generic_dh_product(kind):
    machine, table = MACHINES[kind]
    q, _, _ = random_states(machine, 500, seed=1)
    frames = kin.link_frames(machine, q)
    for i in range(len(q)):
        expected = np.array(oracle.chain(table, q[i]))
        np.testing.assert_allclose(frames[i], expected, atol=1e-12)


@pytest.mark.parametrize("kind", ["cfs", "sdt"])
def test_felt_g_and_angular_velocity_match_finite_differences(kind):
    machine, table = MACHINES[kind]
    q, dq, ddq = random_states(machine, 2000, seed=2)
    g = kin.felt_g(machine, q, dq, ddq)
    w = kin.felt_angular_velocity(machine, q, dq)
    for i in range(len(q)):
        np.testing.assert_allclose(g[i], oracle.felt_g_at(table, q[i], dq[i], ddq[i]), atol=1e-6)
        np.testing.assert_allclose(w[i], oracle.angular_velocity(table, q[i], dq[i]), atol=1e-6)


@pytest.mark.parametrize("kind", ["cfs", "sdt"])
def test_angular_acceleration_and_body_points_match_finite_differences(kind):
    machine, table = MACHINES[kind]
    q, dq, ddq = random_states(machine, 400, seed=3)
    dw = kin.felt_angular_acceleration(machine, q, dq, ddq)
    feet = machine.body_points_m["feet"]
    g_feet = kin.body_point_g(machine, q, dq, ddq, feet)
    for i in range(len(q)):
        expected = oracle.angular_acceleration(table, q[i], dq[i], ddq[i])
        np.testing.assert_allclose(dw[i], expected, atol=1e-6)
        expected_g = oracle.felt_g_at(table, q[i], dq[i], ddq[i], offset=feet)
        np.testing.assert_allclose(g_feet[i], expected_g, atol=1e-6)


@pytest.mark.parametrize("kind", ["cfs", "sdt"])
def test_cross_coupling_is_the_angular_acceleration_due_to_the_arm(kind):
    """With constant joint rates, the part of the gondola's angular acceleration that is there
    only because the arm turns."""
    machine, table = MACHINES[kind]
    q, dq, _ = random_states(machine, 300, seed=4)
    coupling = kin.cross_coupling(machine, q, dq)
    zero = np.zeros(machine.n_axes)
    for i in range(len(q)):
        still_arm = dq[i].copy()
        still_arm[0] = 0.0
        expected = oracle.angular_acceleration(table, q[i], dq[i], zero) - (
            oracle.angular_acceleration(table, q[i], still_arm, zero)
        )
        np.testing.assert_allclose(coupling[i], expected, atol=1e-6)


@pytest.mark.parametrize("kind", ["cfs", "sdt"])
def test_paper_closed_forms_agree_with_the_oracle(kind):
    machine, table = MACHINES[kind]
    q, dq, ddq = random_states(machine, 1000, seed=5)
    for i in range(len(q)):
        gx0 = machine.a1 * dq[i, 0] ** 2 / paper.G
        gy0 = -machine.a1 * ddq[i, 0] / paper.G
        if kind == "cfs":
            g = paper.cfs_g(gx0, gy0, q[i, 1], q[i, 2])
            w = paper.cfs_omega(dq[i, 0], q[i, 1], q[i, 2], dq[i, 1], dq[i, 2])
        else:
            g = paper.sdt_g(gx0, gy0, q[i, 1], q[i, 2], q[i, 3])
            w = paper.sdt_omega(dq[i, 0], dq[i, 1], q[i, 2], q[i, 3], dq[i, 2], dq[i, 3])
        np.testing.assert_allclose(g, oracle.felt_g_at(table, q[i], dq[i], ddq[i]), atol=1e-6)
        np.testing.assert_allclose(w, oracle.angular_velocity(table, q[i], dq[i]), atol=1e-6)


@pytest.mark.parametrize("kind", ["cfs", "sdt"])
def test_scalar_path_equals_array_path(kind):
    machine, _ = MACHINES[kind]
    q, dq, ddq = random_states(machine, 1000, seed=6)
    g = kin.felt_g(machine, q, dq, ddq)
    w = kin.felt_angular_velocity(machine, q, dq)
    c = kin.cross_coupling(machine, q, dq)
    for i in range(len(q)):
        s = kin.felt_state(
            machine, tuple(map(float, q[i])), tuple(map(float, dq[i])), tuple(map(float, ddq[i]))
        )
        assert isinstance(s.gx, float)
        np.testing.assert_allclose((s.gx, s.gy, s.gz), g[i], rtol=0, atol=1e-13)
        np.testing.assert_allclose((s.wx, s.wy, s.wz), w[i], rtol=0, atol=1e-13)
        np.testing.assert_allclose((s.cx, s.cy, s.cz), c[i], rtol=0, atol=1e-13)


def test_any_leading_shape():
    q, dq, ddq = random_states(CFS, 24, seed=7)
    flat = kin.felt_g(CFS, q, dq, ddq)
    shaped = kin.felt_g(CFS, q.reshape(2, 3, 4, 3), dq.reshape(2, 3, 4, 3), ddq.reshape(2, 3, 4, 3))
    assert shaped.shape == (2, 3, 4, 3)
    np.testing.assert_array_equal(shaped.reshape(24, 3), flat)
    one = kin.felt_g(CFS, q[5], dq[5], ddq[5])
    assert one.shape == (3,)
    np.testing.assert_array_equal(one, flat[5])


@pytest.mark.parametrize("machine", [CFS, SDT], ids=["cfs", "sdt"])
def test_at_rest_the_pilot_feels_one_g_head_to_pelvis(machine):
    zero = np.zeros(machine.n_axes)
    np.testing.assert_allclose(kin.felt_g(machine, zero, zero, zero), [0.0, 0.0, 1.0], atol=1e-15)


def test_cfs_nine_g_plateau():
    w = (oracle.G**2 * (81 - 1) / 8.0**2) ** 0.25
    assert w == pytest.approx(3.311, abs=5e-4)
    gx0, gy0 = kin.arm_frame_g(CFS.a1, w, 0.0)
    roll, pitch = kin.gimbal_angles(gx0, gy0, 0.0, 0.0)
    assert roll == pytest.approx(math.atan(math.sqrt(80)), abs=1e-12)
    assert pitch == pytest.approx(0.0, abs=1e-12)
    g = kin.felt_g(CFS, [0.4, roll, pitch], [w, 0.0, 0.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(g, [0.0, 0.0, 9.0], atol=1e-9)
    assert float(kin.g_magnitude(CFS.a1, w, 0.0)) == pytest.approx(9.0, abs=1e-12)
