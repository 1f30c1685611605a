"""The paper's printed formulas (Kvrgic et al.), transcribed for comparison in the tests.

Each function is the equation as printed, with the typos PHYSICS.md lists corrected only where the
function name says so. They are kept out of the engine on purpose: the tests show where they hold
and where the printed inverse picks the wrong quadrant.
"""

from __future__ import annotations

import math

G = 9.80665


def cfs_g(gx0, gy0, q2, q3):
    """Eqs. 8-10."""
    s2, c2, s3, c3 = math.sin(q2), math.cos(q2), math.sin(q3), math.cos(q3)
    return (
        s3 * (gx0 * s2 + c2) - gy0 * c3,
        -gx0 * c2 + s2,
        c3 * (gx0 * s2 + c2) + gy0 * s3,
    )


def cfs_omega(dq1, q2, q3, dq2, dq3):
    """Eqs. 12-14 (phi = q2, theta = q3, omega1 = dq1)."""
    return (
        dq2 * math.cos(q3) - dq1 * math.cos(q2) * math.sin(q3),
        -dq3 - dq1 * math.sin(q2),
        -dq2 * math.sin(q3) - dq1 * math.cos(q2) * math.cos(q3),
    )


def sdt_g(gx0, gy0, q2, q3, q4):
    """Eqs. 21-23."""
    s2, c2 = math.sin(q2), math.cos(q2)
    s3, c3 = math.sin(q3), math.cos(q3)
    s4, c4 = math.sin(q4), math.cos(q4)
    return (
        (c2 * s3 * s4 + s2 * c4) * gx0 + (s2 * s3 * s4 - c2 * c4) * gy0 + c3 * s4,
        -c3 * (c2 * gx0 + s2 * gy0) + s3,
        (c2 * s3 * c4 - s2 * s4) * gx0 + (s2 * s3 * c4 + c2 * s4) * gy0 + c3 * c4,
    )


def sdt_omega(dq1, dq2, q3, q4, dq3, dq4):
    """Eqs. 25-27 with dpsi = dq1 + dq2."""
    dpsi = dq1 + dq2
    s3, c3, s4, c4 = math.sin(q3), math.cos(q3), math.sin(q4), math.cos(q4)
    return (c4 * dq3 - c3 * s4 * dpsi, -dq4 - s3 * dpsi, -s4 * dq3 - c3 * c4 * dpsi)


def cfs_roll(gx0, gy):
    """Eq. 15 with its printed branch fix."""
    q2 = math.atan2(gx0 + gy * math.sqrt(1 - gy * gy + gx0 * gx0), 1 - gy * gy)
    if gy < 0 and gy * gy > 1:
        q2 += math.pi
    return q2


def cfs_pitch_from_gx(gx0, gy0, q2, gx):
    """Eq. 16 (no branch fix is printed for it)."""
    b = gx0 * math.sin(q2) + math.cos(q2)
    return math.atan2(gy0 * b + gx * math.sqrt(b * b + gy0 * gy0 - gx * gx), b * b - gx * gx)


def sdt_roll(p1, gy):
    """Eq. 28 with its printed branch fixes."""
    num = p1 + gy * math.sqrt(1 - gy * gy + p1 * p1)
    q3 = math.atan2(num, 1 - gy * gy)
    if gy < 0 and gy * gy > 1:
        q3 += math.pi
    if gy == 1:
        q3 = math.copysign(math.pi / 2, num)
    return q3


def sdt_pitch_from_gx(p2, p3, gx):
    """Eq. 30 with its printed fixes at Gx = p2."""
    num = gx * math.sqrt(p2 * p2 + p3 * p3 - gx * gx) - p2 * p3
    q4 = math.atan2(num, p2 * p2 - gx * gx)
    if gx == p2:
        q4 = math.copysign(math.pi / 2, num)
    return q4


def eq37_arm_acceleration(w_prev, a, a1, dt):
    """Eq. 37: the arm acceleration for resultant acceleration a (m/s^2), dt^3 and dt^4 dropped."""
    k = 1 + 6 * w_prev**2 * dt**2
    disc = k * (a * a - G * G) / a1**2 - 2 * w_prev**6 * dt**2 - w_prev**4
    return (-2 * w_prev**3 * dt + math.sqrt(disc)) / k
