"""Kinematics of the CFS and SDT: frames, felt G, felt angular motion, and the gondola inverse.

Conventions (see also README "Conventions"):
- Joints as in the paper: CFS q = (arm, roll, pitch); SDT q = (arm, yaw, roll, pitch), yaw relative
  to the arm. Radians, rad/s, rad/s^2.
- Pilot frame = last DH frame, origin at the reference point (roll/pitch intersection):
  x face to back, y left to right, z head to pelvis. Upright at rest, z points down.
- Felt G = (g_vec - a) / g in the pilot frame, in units of g = 9.80665 m/s^2: (0, 0, +1) at rest.

Every function takes one sample or arrays of any leading shape (joints on the last axis) and
returns the same shape. The closed forms are written once over a math namespace `xp`: `numpy` for
arrays, `math` for the fast scalar path of the 5 ms loop (`felt_state`), so both agree to the last
bits of sin and cos.

The two machines share one closed form. The SDT's yaw q2 only turns the arm-frame force G0 about
the vertical; with yaw = 0 the SDT's roll/pitch equations are the CFS's (compare the paper's
eqs. 8-10 with 21-23). So G0 is first turned into the yaw frame, then through roll and pitch.
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from core.errors import Unreachable
from core.machine import Machine

STANDARD_GRAVITY = 9.80665
"""g in m/s^2; G is expressed in units of it."""

ArrayLike = npt.ArrayLike
Array = npt.NDArray[np.float64]


# Forward kinematics of the DH chain.


def dh_transform(theta: ArrayLike, d: float, a: float, alpha: float) -> Array:
    """Standard DH link transform A = Rz(theta) Tz(d) Tx(a) Rx(alpha), shape (..., 4, 4)."""
    theta = np.asarray(theta, dtype=float)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    out = np.zeros((*theta.shape, 4, 4))
    out[..., 0, 0] = ct
    out[..., 0, 1] = -st * ca
    out[..., 0, 2] = st * sa
    out[..., 0, 3] = a * ct
    out[..., 1, 0] = st
    out[..., 1, 1] = ct * ca
    out[..., 1, 2] = -ct * sa
    out[..., 1, 3] = a * st
    out[..., 2, 1] = sa
    out[..., 2, 2] = ca
    out[..., 2, 3] = d
    out[..., 3, 3] = 1.0
    return out


def link_frames(machine: Machine, q: ArrayLike) -> Array:
    """Pose of the base and of every link frame in the base frame, shape (..., n + 1, 4, 4).

    Index 0 is the base (identity); index n is the gondola, whose frame is the pilot frame.
    """
    q = np.asarray(q, dtype=float)
    frames = np.empty((*q.shape[:-1], machine.n_axes + 1, 4, 4))
    frames[..., 0, :, :] = np.eye(4)
    for i, row in enumerate(machine.dh):
        link = dh_transform(
            q[..., i] + math.radians(row.theta_offset_deg),
            row.d_m,
            row.a_m,
            math.radians(row.alpha_deg),
        )
        frames[..., i + 1, :, :] = frames[..., i, :, :] @ link
    return frames


def pilot_pose(machine: Machine, q: ArrayLike) -> Array:
    """Pose of the pilot frame in the base frame, shape (..., 4, 4)."""
    return link_frames(machine, q)[..., -1, :, :]


def body_point_position(machine: Machine, q: ArrayLike, offset_m: ArrayLike) -> Array:
    """Base-frame position of a point given in the pilot frame (e.g. a body point), m."""
    pose = pilot_pose(machine, q)
    r = np.asarray(offset_m, dtype=float)
    return pose[..., :3, :3] @ r + pose[..., :3, 3]


# Felt G and angular motion: closed forms, written once for numpy and for math.


def arm_frame_g(a1: float, w: Any, dw: Any) -> tuple[Any, Any]:
    """Paper eq. 6: force in the arm frame, (Gx0, Gy0); Gz0 is always -1.

    Gx0 = a1 w^2 / g is the radial (centripetal) part, Gy0 = -a1 w' / g the tangential part.
    """
    return a1 * w * w / STANDARD_GRAVITY, -a1 * dw / STANDARD_GRAVITY


def _joints(has_yaw: bool, q: Any) -> tuple[Any, Any, Any, Any]:
    """(arm, yaw, roll, pitch) from a joint vector; yaw is 0 on the CFS."""
    if has_yaw:
        return q[0], q[1], q[2], q[3]
    return q[0], 0.0 * q[0], q[1], q[2]


def _g_from_g0(xp: ModuleType, gx0: Any, gy0: Any, yaw: Any, roll: Any, pitch: Any) -> tuple:
    """Felt G in the pilot frame from the arm-frame force and the gondola angles.

    CFS: paper eqs. 8-10 (yaw = 0). SDT: eqs. 21-23. (p1, t) is G0 turned into the yaw frame:
    p1 is the paper's p1 and t = -p3.
    """
    cy, sy = xp.cos(yaw), xp.sin(yaw)
    p1 = cy * gx0 + sy * gy0
    t = -sy * gx0 + cy * gy0
    cr, sr = xp.cos(roll), xp.sin(roll)
    cp, sp = xp.cos(pitch), xp.sin(pitch)
    b = sr * p1 + cr
    return sp * b - cp * t, sr - cr * p1, cp * b + sp * t


def _omega(xp: ModuleType, dpsi: Any, roll: Any, pitch: Any, droll: Any, dpitch: Any) -> tuple:
    """Felt angular velocity in the pilot frame (paper eqs. 12-14 CFS, 25-27 SDT).

    dpsi is the yaw rate seen from the ground: the arm rate, plus the gondola yaw rate on the SDT.
    """
    cr, sr = xp.cos(roll), xp.sin(roll)
    cp, sp = xp.cos(pitch), xp.sin(pitch)
    return (
        droll * cp - dpsi * cr * sp,
        -dpitch - dpsi * sr,
        -droll * sp - dpsi * cr * cp,
    )


def _vertical_in_pilot(xp: ModuleType, roll: Any, pitch: Any) -> tuple:
    """The base z axis (up) expressed in the pilot frame: the direction of arm and yaw rotation."""
    cr, sr = xp.cos(roll), xp.sin(roll)
    cp, sp = xp.cos(pitch), xp.sin(pitch)
    return -cr * sp, -sr, -cr * cp


def _cross(a: tuple, b: tuple) -> tuple:
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def _felt(xp: ModuleType, a1: float, has_yaw: bool, q: Any, dq: Any, ddq: Any) -> tuple:
    """Felt G, angular velocity, angular acceleration and cross-coupling, pilot frame.

    Angular acceleration: the time derivative of `_omega` (the pilot-frame derivative of omega
    equals omega-dot of the base frame turned into the pilot frame, since omega x omega = 0). It is
    split as  w' = (gimbal accelerations) + psi'' e + psi' (e x w),  e the vertical in the pilot
    frame; the cross-coupled (Coriolis) part due to the arm is q1' (e x w) (PHYSICS.md).
    """
    _, yaw, roll, pitch = _joints(has_yaw, q)
    w_arm, dyaw, droll, dpitch = _joints(has_yaw, dq)
    dw_arm, ddyaw, ddroll, ddpitch = _joints(has_yaw, ddq)
    gx0, gy0 = arm_frame_g(a1, w_arm, dw_arm)
    g = _g_from_g0(xp, gx0, gy0, yaw, roll, pitch)
    dpsi, ddpsi = w_arm + dyaw, dw_arm + ddyaw
    omega = _omega(xp, dpsi, roll, pitch, droll, dpitch)
    e = _vertical_in_pilot(xp, roll, pitch)
    e_x_omega = _cross(e, omega)
    cp, sp = xp.cos(pitch), xp.sin(pitch)
    gimbal = (ddroll * cp - droll * sp * dpitch, -ddpitch, -ddroll * sp - droll * cp * dpitch)
    domega = tuple(gimbal[i] + ddpsi * e[i] + dpsi * e_x_omega[i] for i in range(3))
    coupling = tuple(w_arm * c for c in e_x_omega)
    return g, omega, domega, coupling


def _split(q: ArrayLike) -> Array:
    """Joint axis first, so the closed forms index joints as q[i]."""
    return np.moveaxis(np.asarray(q, dtype=float), -1, 0)


def _stack(parts: tuple) -> Array:
    return np.stack(np.broadcast_arrays(*parts), axis=-1)


def felt_g(machine: Machine, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike) -> Array:
    """Felt G at the reference point, pilot frame, shape (..., 3) = (Gx, Gy, Gz)."""
    _, yaw, roll, pitch = _joints(machine.has_yaw, _split(q))
    gx0, gy0 = arm_frame_g(machine.a1, _split(dq)[0], _split(ddq)[0])
    return _stack(_g_from_g0(np, gx0, gy0, yaw, roll, pitch))


def felt_angular_velocity(machine: Machine, q: ArrayLike, dq: ArrayLike) -> Array:
    """Angular velocity the pilot feels, pilot frame, rad/s, shape (..., 3)."""
    qs, dqs = _split(q), _split(dq)
    _, _, roll, pitch = _joints(machine.has_yaw, qs)
    w_arm, dyaw, droll, dpitch = _joints(machine.has_yaw, dqs)
    return _stack(_omega(np, w_arm + dyaw, roll, pitch, droll, dpitch))


def felt_angular_acceleration(
    machine: Machine, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike
) -> Array:
    """Angular acceleration of the gondola, pilot frame, rad/s^2, shape (..., 3)."""
    _, _, domega, _ = _felt(np, machine.a1, machine.has_yaw, _split(q), _split(dq), _split(ddq))
    return _stack(domega)


def cross_coupling(machine: Machine, q: ArrayLike, dq: ArrayLike) -> Array:
    """Cross-coupled angular acceleration q1' e x w: arm rotation times gimbal rotation.

    Pilot frame, rad/s^2, shape (..., 3). Zero when the gimbals are still. Vestibular threshold is
    about 2 deg/s^2; larger values cause the tumbling sensation of an offset.
    """
    qs, dqs = _split(q), _split(dq)
    zeros = np.zeros_like(qs)
    *_, coupling = _felt(np, machine.a1, machine.has_yaw, qs, dqs, zeros)
    return _stack(coupling)


def body_point_g(
    machine: Machine, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike, offset_m: ArrayLike
) -> Array:
    """Felt G at a point offset r (pilot frame, m) from the reference point, shape (..., 3).

    G_p = G - (w' x r + w x (w x r)) / g: the point's extra acceleration as a rigid-body point of
    the gondola (beyond the paper, which only gives the reference point).
    """
    g, omega, domega, _ = _felt(np, machine.a1, machine.has_yaw, _split(q), _split(dq), _split(ddq))
    r = tuple(np.asarray(offset_m, dtype=float)[..., i] for i in range(3))
    w_x_r = _cross(omega, r)
    extra = tuple(a + b for a, b in zip(_cross(domega, r), _cross(omega, w_x_r), strict=True))
    return _stack(tuple(gi - ei / STANDARD_GRAVITY for gi, ei in zip(g, extra, strict=True)))


class FeltState(NamedTuple):
    """What the pilot feels at one instant (scalar path). G in g, rates in rad/s, rad/s^2."""

    gx: float
    gy: float
    gz: float
    wx: float
    wy: float
    wz: float
    cx: float
    cy: float
    cz: float

    @property
    def g(self) -> float:
        return math.sqrt(self.gx * self.gx + self.gy * self.gy + self.gz * self.gz)


def felt_state(
    machine: Machine, q: tuple[float, ...], dq: tuple[float, ...], ddq: tuple[float, ...]
) -> FeltState:
    """Felt G, angular velocity and cross-coupling for one sample, plain floats (5 ms loop)."""
    g, omega, _, coupling = _felt(math, machine.a1, machine.has_yaw, q, dq, ddq)
    return FeltState(*g, *omega, *coupling)


def g_magnitude(a1: float, w: ArrayLike, dw: ArrayLike) -> Array:
    """|G| from the arm state alone: sqrt(a1^2 (w^4 + w'^2) + g^2) / g (paper eq. 32)."""
    w, dw = np.asarray(w, dtype=float), np.asarray(dw, dtype=float)
    return np.sqrt(a1 * a1 * (w**4 + dw * dw) + STANDARD_GRAVITY**2) / STANDARD_GRAVITY


# Inverse: gondola angles for a wanted force.


def _wrap_near(angle: Array, reference: Array) -> Array:
    """The angle + 2 pi k nearest the reference."""
    return reference + np.remainder(angle - reference + np.pi, 2.0 * np.pi) - np.pi


def _first_bad(mask: Array) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(mask)[0]) if mask.ndim else ()


def _check_reach(quantity: str, wanted: Array, reach: Array) -> Array:
    """Clamp an excess below 1e-9 G (rounding, far below anything a person feels); raise
    Unreachable for anything more."""
    excess = np.abs(wanted) - reach
    bad = excess > 1e-9 + 1e-12 * reach
    if np.any(bad):
        where = _first_bad(bad)
        value = float(wanted[where] if wanted.ndim else wanted)
        r = float(reach[where] if reach.ndim else reach)
        raise Unreachable(quantity, value, (-r, r), index=where)
    return np.clip(wanted, -reach, reach)


def gimbal_angles(
    gx0: ArrayLike,
    gy0: ArrayLike,
    gy: ArrayLike,
    gx: ArrayLike,
    *,
    yaw: ArrayLike = 0.0,
    previous: tuple[ArrayLike, ArrayLike] | None = None,
) -> tuple[Array, Array]:
    """Roll and pitch (rad) that give the wanted Gy and Gx with Gz > 0 (eyeballs down).

    gx0, gy0: arm-frame force (`arm_frame_g`); yaw: SDT gondola yaw q2 (0 on the CFS).
    Roll from Gy = s_r - c_r p1 = R sin(roll - d), R = sqrt(1 + p1^2), d = atan2(p1, 1).
    Pitch from Gx = s_p b - c_p t = R' sin(pitch - e), Gz = R' cos(pitch - e), R' = hypot(b, t).
    Each has two solutions per turn; the principal ones have Gz > 0 for pitch and b >= 0 for roll,
    and are taken with atan2 of the two legs of the triangle, never asin. This replaces the
    paper's atan2 forms (eqs. 15-18, 28-31), which take the quadrant from a denominator whose
    sign is not that of the cosine and so pick the wrong branch in parts of the domain.

    With `previous` (roll, pitch), both roll branches (each with its Gz > 0 pitch) are shifted by
    2 pi k to the previous angles and the nearer pair is returned, so a trajectory never jumps by
    pi, not even through the singular point b = 0. Unreachable names the component, the wanted
    value and the reachable range, and carries `.index`, the first failing sample.
    """
    gx0, gy0 = np.asarray(gx0, dtype=float), np.asarray(gy0, dtype=float)
    gy, gx = np.asarray(gy, dtype=float), np.asarray(gx, dtype=float)
    yaw = np.asarray(yaw, dtype=float)
    cy, sy = np.cos(yaw), np.sin(yaw)
    p1 = cy * gx0 + sy * gy0
    t = -sy * gx0 + cy * gy0

    reach_y = np.sqrt(1.0 + p1 * p1)
    gy = _check_reach("gy", *np.broadcast_arrays(gy, reach_y))
    delta = np.arctan2(p1, 1.0)
    # b = s_r p1 + c_r = R cos(roll - d): +sqrt(R^2 - Gy^2) on the first roll branch, minus it on
    # the second. The angle is atan2(Gy, b), not asin(Gy / R): asin loses half the digits where
    # Gy is close to R, atan2 keeps them all; the square root is written as a product for the same
    # reason.
    b_first = _leg(reach_y, gy)
    swing = np.arctan2(gy, b_first)

    def pitch_for(b: Array) -> tuple[Array, Array]:
        reach_x = np.hypot(b, t)
        wanted = _check_reach("gx", *np.broadcast_arrays(gx, reach_x))
        pitch = np.arctan2(t, b) + np.arctan2(wanted, _leg(reach_x, wanted))
        return pitch, reach_x

    roll_a = delta + swing
    pitch_a, reach_a = pitch_for(b_first)
    if previous is None:
        roll, pitch = _wrap_near(roll_a, 0.0 * roll_a), _wrap_near(pitch_a, 0.0 * pitch_a)
        pitch = np.where(reach_a > 0.0, pitch, 0.0)
        return _scalar_or(roll), _scalar_or(pitch)

    prev_roll = np.asarray(previous[0], dtype=float)
    prev_pitch = np.asarray(previous[1], dtype=float)
    roll_b = delta + np.pi - swing
    pitch_b, reach_b = pitch_for(-b_first)
    candidates = []
    for roll_c, pitch_c, reach_c in ((roll_a, pitch_a, reach_a), (roll_b, pitch_b, reach_b)):
        roll_c = _wrap_near(roll_c, prev_roll)
        # At R' = 0 the pitch is free (no force in the pitch plane): keep the previous one.
        pitch_c = np.where(reach_c > 0.0, _wrap_near(pitch_c, prev_pitch), prev_pitch)
        cost = np.abs(roll_c - prev_roll) + np.abs(pitch_c - prev_pitch)
        candidates.append((roll_c, pitch_c, cost))
    (ra, pa, ca), (rb, pb, cb) = candidates
    use_b = cb < ca
    return _scalar_or(np.where(use_b, rb, ra)), _scalar_or(np.where(use_b, pb, pa))


def _leg(hypotenuse: Array, side: Array) -> Array:
    """sqrt(h^2 - s^2) of a right triangle, accurate when s is close to h."""
    return np.sqrt(np.maximum((hypotenuse - side) * (hypotenuse + side), 0.0))


def _scalar_or(x: Array) -> Array:
    return x[()] if isinstance(x, np.ndarray) and x.ndim == 0 else x
