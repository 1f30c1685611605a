"""Independent oracles for the tests: a generic DH chain and finite differences.

Nothing here imports the engine. The DH tables are PHYSICS.md's (the paper's Table 1, and Table 2
with its q2/q3 typos corrected), written out again so that a wrong preset file is caught too.
Felt G is (g_vec - a) / g in the gondola frame, with a the second time derivative of the pilot
point's position, taken by a 4th-order central difference along q(t) = q + dq t + ddq t^2 / 2.
"""

from __future__ import annotations

import math

import numpy as np

G = 9.80665
H = 1e-3  # finite-difference step, s: truncation ~H^4, round-off ~1e-16 / H^2

CFS_A1 = 8.0
SDT_A1, SDT_D2 = 2.394, 1.957


def cfs_table(a1: float = CFS_A1) -> list[tuple[float, float, float, float]]:
    """(theta offset rad, d m, a m, alpha rad) per link."""
    return [
        (0.0, 0.0, a1, math.pi / 2),
        (math.pi / 2, 0.0, 0.0, math.pi / 2),
        (math.pi / 2, 0.0, 0.0, -math.pi / 2),
    ]


def sdt_table(a1: float = SDT_A1, d2: float = SDT_D2) -> list[tuple[float, float, float, float]]:
    return [
        (0.0, 0.0, a1, 0.0),
        (0.0, d2, 0.0, math.pi / 2),
        (math.pi / 2, 0.0, 0.0, math.pi / 2),
        (math.pi / 2, 0.0, 0.0, -math.pi / 2),
    ]


def link(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Rz(theta) Tz(d) Tx(a) Rx(alpha) as a product of elementary transforms."""
    rz = np.eye(4)
    rz[:2, :2] = [[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]]
    tz = np.eye(4)
    tz[2, 3] = d
    tx = np.eye(4)
    tx[0, 3] = a
    rx = np.eye(4)
    rx[1:3, 1:3] = [[math.cos(alpha), -math.sin(alpha)], [math.sin(alpha), math.cos(alpha)]]
    return rz @ tz @ tx @ rx


def chain(table, q) -> list[np.ndarray]:
    """Base and every link frame."""
    frames = [np.eye(4)]
    for (offset, d, a, alpha), qi in zip(table, q, strict=True):
        frames.append(frames[-1] @ link(qi + offset, d, a, alpha))
    return frames


def tip(table, q) -> np.ndarray:
    return chain(table, q)[-1]


def _along(q, dq, ddq, t):
    return np.asarray(q) + np.asarray(dq) * t + 0.5 * np.asarray(ddq) * t * t


def _second_derivative(f, h=H):
    return (-f(2 * h) + 16 * f(h) - 30 * f(0.0) + 16 * f(-h) - f(-2 * h)) / (12 * h * h)


def _first_derivative(f, h=H):
    return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)


def felt_g_at(table, q, dq, ddq, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Felt G at a point fixed in the gondola (offset in the gondola frame), gondola frame."""
    r = np.array([*offset, 1.0])

    def position(t):
        return (tip(table, _along(q, dq, ddq, t)) @ r)[:3]

    accel = _second_derivative(position)
    rot = tip(table, q)[:3, :3]
    return rot.T @ (np.array([0.0, 0.0, -G]) - accel) / G


def angular_velocity(table, q, dq, ddq=None, h=H) -> np.ndarray:
    """Body-frame angular velocity from R^T dR/dt."""
    ddq = np.zeros(len(q)) if ddq is None else ddq
    rot = tip(table, q)[:3, :3]
    drot = _first_derivative(lambda t: tip(table, _along(q, dq, ddq, t))[:3, :3], h)
    skew = rot.T @ drot
    return np.array([skew[2, 1], skew[0, 2], skew[1, 0]])


def angular_acceleration(table, q, dq, ddq, h=2e-4) -> np.ndarray:
    """Body-frame angular acceleration: derivative of the body-frame angular velocity.

    A smaller step than H: gimbal accelerations of hundreds of rad/s^2 make the higher
    derivatives of the path large, and the nested differences still keep round-off near 1e-9.
    """

    def omega(t):
        qt = _along(q, dq, ddq, t)
        dqt = np.asarray(dq) + np.asarray(ddq) * t
        return angular_velocity(table, qt, dqt, ddq, h)

    return _first_derivative(omega, h)
