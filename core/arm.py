"""Arm motion: the arm speed that gives a commanded G exactly, and jerk-limited speed changes.

G depends on the arm only through K = w^4 + w'^2 = ((G g)^2 - g^2) / a1^2 (paper eq. 32), so a G(t)
fixes |w'| = sqrt(K - w^4) at every instant. Where K rises the arm speeds up (w' = +sqrt), where it
falls it slows down (w' = -sqrt). PHYSICS.md, "Arm motion for a commanded G(t)":

- Rising parts are integrated forward in time. The paper's eq. 37 takes one Euler step and drops the
  dt^3, dt^4 terms; here the ODE w' = sqrt(K(t) - w^4) is integrated with fourth-order steps (K at
  the half steps from the analytic command; see `_rising` for the stiff stretches), and each
  sample's w' is then taken from the constraint itself, so G is exact at every sample to rounding
  and w follows the true solution to about 1e-10 rad/s on the lemniscate spin-up.
- Falling parts cannot be integrated forward (the discriminant goes negative at once): a falling
  segment is a rising one played backwards, so it is integrated backwards in time from its end,
  where the arm sits on the radial curve w^4 = K.
- The forward solution F (clamped onto the radial curve where K falls) and the backward solution B
  (clamped onto it where K rises, seen forwards) are both upper bounds of the true speed, and the
  true speed is min(F, B): on rising parts B sits on the curve above F, on falling parts F sits on
  the curve above B, and on a plateau both lie on the curve, where they meet. Where the two cross
  off the curve (a peak too short for them to meet) w' changes sign in one step: the exact profile
  does not exist there, which the arm's jerk limit then reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.kinematics import STANDARD_GRAVITY


def k_of_g(a1: float, g: np.ndarray | float) -> np.ndarray | float:
    """K = w^4 + w'^2 for a felt G at arm radius a1 (rad^4/s^4)."""
    return (np.square(g) - 1.0) * (STANDARD_GRAVITY / a1) ** 2


def speed_on_curve(a1: float, g: np.ndarray | float) -> np.ndarray | float:
    """Arm speed (rad/s) that gives G with no angular acceleration: w = K^(1/4)."""
    return np.power(k_of_g(a1, g), 0.25)


STIFF = 0.25
"""Above this lambda * dt the rising ODE is stiff and is stepped implicitly (see `_rising`)."""


def _rising(k_samples: list[float], k_mid: list[float], w0: float, dt: float) -> np.ndarray:
    """Integrate w' = sqrt(max(K - w^4, 0)) from w0 over the samples, never above the curve.

    k_samples[i] is K at sample i, k_mid[i] K halfway between samples i and i+1. Three step kinds:
    - K constant over the step (a plateau): the smooth second-order form w'' = -2 w^3 (the
      derivative of w^4 + w'^2 = K), classical Runge-Kutta on (w, w'); the arm lands on the curve
      when w' reaches zero. This is what makes the lemniscate spin-up exact to 1e-10 rad/s: the
      first-order form has an infinite slope in w at the landing.
    - K changing and w well below the curve: classical Runge-Kutta on the first-order form.
    - K changing and w close to the curve (quasi-static tracking: a gradual onset, the first and
      last moments of every ramp): the ODE is stiff there, lambda = 2 w^3 / w' reaching
      10^3-10^4 1/s. An explicit step rings, and so does the implicit trapezoid, which is not
      L-stable; BDF2, w2 = (4 w1 - w0) / 3 + (2 dt / 3) w2' with w2' from the constraint, follows
      the slow manifold. Its equation is solved by a safeguarded Newton iteration (backward Euler,
      the paper's per-step equation solved exactly, on the very first step).
    Where K and w already sit on a plateau the samples are filled without stepping.
    """
    n = len(k_samples)
    out = np.empty(n)
    w = min(w0, k_samples[0] ** 0.25)
    out[0] = w
    half = 0.5 * dt
    sqrt = math.sqrt
    i = 0
    while i < n - 1:
        k0, km, k1 = k_samples[i], k_mid[i], k_samples[i + 1]
        top = k1**0.25
        d0 = k0 - w**4
        if k0 == km == k1:
            if d0 <= 0.0:
                j = i + 1
                while j < n - 1 and k_samples[j + 1] == k0 and k_mid[j] == k0:
                    j += 1
                out[i + 1 : j + 1] = w
                i = j
                continue
            w, s = _plateau_step(w, sqrt(d0), dt)
            if s <= 0.0 or w > top:
                w = top
        elif d0 > 0.0 and 2.0 * w**3 * dt < STIFF * sqrt(d0):
            s1 = sqrt(d0)
            w2 = w + half * s1
            d2 = km - w2**4
            s2 = sqrt(d2) if d2 > 0.0 else 0.0
            w3 = w + half * s2
            d3 = km - w3**4
            s3 = sqrt(d3) if d3 > 0.0 else 0.0
            w4 = w + dt * s3
            d4 = k1 - w4**4
            s4 = sqrt(d4) if d4 > 0.0 else 0.0
            w = min(w + dt * (s1 + 2.0 * s2 + 2.0 * s3 + s4) / 6.0, top)
        elif i > 0:
            w = _implicit_step((4.0 * w - out[i - 1]) / 3.0, k1, top, 2.0 * dt / 3.0)
        else:
            w = _implicit_step(w, k1, top, dt)
        i += 1
        out[i] = w
    return out


def _plateau_step(w: float, s: float, dt: float) -> tuple[float, float]:
    """One Runge-Kutta step of w' = s, s' = -2 w^3 (constant K)."""
    half = 0.5 * dt
    a_s = -2.0 * w**3
    b_w, b_s = w + half * s, s + half * a_s
    b_a = -2.0 * b_w**3
    c_w, c_s = w + half * b_s, s + half * b_a
    c_a = -2.0 * c_w**3
    d_w, d_s = w + dt * c_s, s + dt * c_a
    d_a = -2.0 * d_w**3
    return (
        w + dt * (s + 2.0 * b_s + 2.0 * c_s + d_s) / 6.0,
        s + dt * (a_s + 2.0 * b_a + 2.0 * c_a + d_a) / 6.0,
    )


def _implicit_step(base: float, k1: float, top: float, half: float) -> float:
    """Root of x = base + half sqrt(k1 - x^4) on [base, top]; the left side minus the right grows
    with x, so the root is unique and a bracketed Newton iteration finds it."""
    if base >= top:
        return top
    lo, hi = base, top
    x = base
    for _ in range(60):
        d = k1 - x**4
        r = math.sqrt(d) if d > 0.0 else 0.0
        f = x - base - half * r
        if f > 0.0:
            hi = x
        else:
            lo = x
        step = f / (1.0 + half * 2.0 * x**3 / r) if r > 0.0 else hi - x
        nxt = x - step
        if not lo < nxt < hi:
            nxt = 0.5 * (lo + hi)
        if abs(nxt - x) <= 1e-15 * x:
            return nxt
        x = nxt
    return x


def exact_g_speed(
    k: np.ndarray, k_mid: np.ndarray, dt: float, *, w_start: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Arm speed w and acceleration w' (rad/s, rad/s^2) that give K exactly at every sample.

    k: K at the samples (N,); k_mid: K halfway between them (N - 1,). The arm starts at w_start
    (default: on the radial curve of k[0]) and ends on the radial curve of k[-1], i.e. the command
    must end on a plateau. Implements the forward/backward scheme of the module docstring.
    """
    forward = _rising(k.tolist(), k_mid.tolist(), k[0] ** 0.25 if w_start is None else w_start, dt)
    backward = _rising(k[::-1].tolist(), k_mid[::-1].tolist(), k[-1] ** 0.25, dt)[::-1]
    w = np.minimum(forward, backward)
    slack = np.sqrt(np.maximum(k - w**4, 0.0))
    sign = np.where(forward < backward, 1.0, np.where(backward < forward, -1.0, 0.0))
    return w, sign * slack


def arm_angle(w: np.ndarray, dw: np.ndarray, dt: float, q0: float = 0.0) -> np.ndarray:
    """Arm angle from sampled speed and acceleration: trapezoid with the end-slope correction
    (exact for cubics in w, i.e. Hermite integration), rad."""
    steps = 0.5 * dt * (w[1:] + w[:-1]) + dt * dt / 12.0 * (dw[:-1] - dw[1:])
    return q0 + np.concatenate(([0.0], np.cumsum(steps)))


def smoothstep(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Septic smoothstep s(x) = 35 x^4 - 84 x^5 + 70 x^6 - 20 x^7 on [0, 1], with s' and s''.

    A move along it starts and ends with zero rate, acceleration, jerk and snap: the gimbal
    angles, which follow the arm's acceleration (pitch) and speed squared (roll), then start and end
    without a step in their jerk either.
    """
    x = np.clip(x, 0.0, 1.0)
    s = x**4 * (35.0 + x * (-84.0 + x * (70.0 - 20.0 * x)))
    ds = 140.0 * x**3 * (1.0 - x) ** 3
    dds = 420.0 * x**2 * (1.0 - x) ** 2 * (1.0 - 2.0 * x)
    return s, ds, dds


def smooth_change_duration(
    delta: float, *, vel: float, acc: float, jerk: float, floor: float = 0.0
) -> float:
    """Shortest duration T of a `smoothstep` change of size `delta` whose rate, acceleration and
    jerk stay within the limits (peaks of the first three derivatives of s: 35/16, 7.513, 84)."""
    d = abs(delta)
    if d == 0.0:
        return floor
    return max(
        floor, 2.1875 * d / vel, math.sqrt(7.5133 * d / acc), (84.0 * d / jerk) ** (1.0 / 3.0)
    )


def quintic_stop(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic Hermite bases on [0, 1] from (value, slope, curvature) at 0 to zero at 1 (H0, H1,
    H2), for a value y0 H0 + y1 T H1 + y2 T^2 H2."""
    h0 = 1.0 - x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
    h1 = x - x**3 * (6.0 - 8.0 * x + 3.0 * x * x)
    h2 = 0.5 * x * x * (1.0 - x) ** 3
    return h0, h1, h2


_X = np.linspace(0.0, 1.0, 65)
_SECOND = (
    -60.0 * _X + 180.0 * _X**2 - 120.0 * _X**3,
    -36.0 * _X + 96.0 * _X**2 - 60.0 * _X**3,
    1.0 - 9.0 * _X + 18.0 * _X**2 - 10.0 * _X**3,
)
_THIRD = (
    -60.0 + 360.0 * _X - 360.0 * _X**2,
    -36.0 + 192.0 * _X - 180.0 * _X**2,
    -9.0 + 36.0 * _X - 30.0 * _X**2,
)


def _peak(coef: tuple[float, float, float], bases: tuple[np.ndarray, ...]) -> float:
    """Largest |derivative in x| of the quintic with these coefficients on [0, 1]."""
    return float(np.max(np.abs(sum(c * b for c, b in zip(coef, bases, strict=True)))))


def quintic_stop_integral(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrals from 0 to x of the bases of `quintic_stop` (1/2, 1/10 and 1/120 at x = 1)."""
    i0 = x - x**4 * (2.5 - 3.0 * x + x * x)
    i1 = 0.5 * x * x - x**4 * (1.5 - 1.6 * x + 0.5 * x * x)
    i2 = x**3 / 6.0 - x**4 * (0.375 - 0.3 * x + x * x / 12.0)
    return i0, i1, i2


@dataclass(frozen=True)
class Settling:
    """Where the arm's landing on (or take-off from) a plateau was rounded, and what it cost."""

    start: float
    end: float
    deviation: float
    """Largest |G - G_cmd| over the rounded stretch."""


def settle_landings(
    t: np.ndarray,
    w: np.ndarray,
    dw: np.ndarray,
    *,
    a1: float,
    g_cmd: np.ndarray,
    windows: list[tuple[float, float]],
    max_deviation: float,
    soft: float,
    snap_scale: float,
    crackle_scale: float,
) -> tuple[np.ndarray, np.ndarray, list[Settling], list[float]]:
    """Round the arm's landings on a G plateau.

    With exact G the arm lands on a plateau's radial curve with w'' = -2 w^3 (the constant-G
    deceleration) and stops decelerating at once: a step of the arm's jerk, i.e. an impulse in the
    pitch acceleration, which carries the tangential force. Where the last w' before a landing
    exceeds `soft` rad/s^2, the end of the approach is replaced by a quintic in w' that starts with
    the exact solution's w', w'' and its derivative, and lands with all three zero exactly on the
    plateau speed (its integral fixes its duration). Among starts inside the corner window
    (lo, hi) that contains the landing, the gentlest for the gimbals whose |G - g_cmd| stays
    within `max_deviation` and that lands before the window ends wins: pitch acceleration goes
    with the arm's snap and pitch jerk with its next derivative, so a candidate scores the larger
    of its peak snap / `snap_scale` and peak crackle / `crackle_scale`. Take-offs are landings in
    reversed time: call this on the reversed arrays with -dw.

    Returns the new (w, dw), the roundings made, and the times of landings it could not round.
    """
    dt = float(t[1] - t[0])
    jerk = np.gradient(dw, dt)
    snap = np.gradient(jerk, dt)
    w, dw = w.copy(), dw.copy()
    done: list[Settling] = []
    failed: list[float] = []
    # A landing stays on the curve: a smooth G top only touches it for one sample on its way
    # from speeding up to slowing down, and needs no rounding.
    landed = np.concatenate((dw[2:] == 0.0, [True]))
    # Hard is a landing whose last step in w' is large: the sample just before it may happen to
    # fall where w' is already small while the arm still decelerates at -2 w^3.
    last_step = np.maximum(dw[:-1], np.concatenate(([0.0], dw[:-2] - dw[1:-1])))
    for e in np.flatnonzero((last_step > soft) & (dw[:-1] > 0.0) & (dw[1:] == 0.0) & landed) + 1:
        window = next(((lo, hi) for lo, hi in windows if lo <= t[e] <= hi), None)
        best = None
        if window is not None:
            best = _best_landing(
                t,
                w,
                dw,
                jerk,
                snap,
                e,
                window,
                a1=a1,
                g_cmd=g_cmd,
                max_deviation=max_deviation,
                scales=(snap_scale, crackle_scale),
            )
        if best is None:
            failed.append(float(t[e]))
            continue
        start, stop, new_w, new_dw, deviation, duration = best
        w[start:stop], dw[start:stop] = new_w, new_dw
        # A quintic shorter than the exact approach lands early: the rest is on the plateau.
        w[stop : e + 1], dw[stop : e + 1] = w[e], 0.0
        done.append(
            Settling(start=float(t[start]), end=float(t[start] + duration), deviation=deviation)
        )
    return w, dw, done, failed


def _best_landing(
    t: np.ndarray,
    w: np.ndarray,
    dw: np.ndarray,
    jerk: np.ndarray,
    snap: np.ndarray,
    e: int,
    window: tuple[float, float],
    *,
    a1: float,
    g_cmd: np.ndarray,
    max_deviation: float,
    scales: tuple[float, float],
) -> tuple[int, int, np.ndarray, np.ndarray, float, float] | None:
    """The gentlest quintic landing for the landing at sample e (see `settle_landings`)."""
    dt = float(t[1] - t[0])
    w_plateau = w[e]
    best = None
    best_score = math.inf
    start = e - 1
    while start >= 0 and t[start] >= window[0]:
        y0, y1, y2 = dw[start], jerk[start], snap[start]
        roots = np.roots([y2 / 120.0, y1 / 10.0, y0 / 2.0, -(w_plateau - w[start])])
        real = roots[(np.abs(roots.imag) < 1e-12) & (roots.real > 0.0)].real
        if len(real) and t[start] + real.min() <= window[1]:
            duration = float(real.min())
            stop = min(start + int(duration / dt) + 1, len(t))
            x = (t[start:stop] - t[start]) / duration
            coef = (y0, y1 * duration, y2 * duration**2)
            new_dw = sum(c * b for c, b in zip(coef, quintic_stop(x), strict=True))
            rise = sum(c * b for c, b in zip(coef, quintic_stop_integral(x), strict=True))
            new_w = w[start] + duration * rise
            g = np.sqrt(a1 * a1 * (new_w**4 + new_dw**2) + STANDARD_GRAVITY**2) / STANDARD_GRAVITY
            deviation = float(np.max(np.abs(g - g_cmd[start:stop])))
            score = max(
                _peak(coef, _SECOND) / duration**2 / scales[0],
                _peak(coef, _THIRD) / duration**3 / scales[1],
            )
            if deviation <= max_deviation and score < best_score:
                best_score = score
                best = (start, stop, new_w, new_dw, deviation, duration)
        start -= 1
    return best


class Tracker:
    """One gimbal following a target angle as closely as its limits allow, one sample at a time.

    A cascade like a drive's own: the angle error asks for a rate (the target's rate plus the
    error times `pole`, but never more than the axis can still brake from with half its
    acceleration, sqrt(acc |e|)), the rate error asks for an acceleration the same way (four times
    faster, and never more than half the jerk can take back, sqrt(jerk |e'|)), and the
    acceleration moves toward it at most at the jerk limit. The square-root laws are the switching
    curves of a time-optimal stop, so a saturated level brakes in time instead of overshooting and
    winding up. Where the target moves faster than the axis can, the axis lags and then catches
    up. Used by brakes (`core.replan`) and by the runner's E-stop reaction.
    """

    def __init__(
        self,
        *,
        angle: float,
        rate: float,
        acc: float,
        vel_limit: float,
        acc_limit: float,
        jerk_limit: float,
        pole: float,
    ) -> None:
        self.angle, self.rate, self.acc = angle, rate, acc
        self.vel_limit, self.acc_limit, self.jerk_limit = vel_limit, acc_limit, jerk_limit
        self.pole = pole
        self._target: float | None = None
        self._target_rate = 0.0

    def step(self, target: float, dt: float) -> tuple[float, float, float]:
        """Advance one sample toward `target` (the wanted angle at the end of the sample).

        The target's rate and acceleration are fed forward from backward differences of the
        targets given so far. Returns (angle, rate, acceleration) at the end of the sample.
        """
        if self._target is None:
            self._target = target
        target_rate = (target - self._target) / dt
        target_acc = (target_rate - self._target_rate) / dt
        self._target, self._target_rate = target, target_rate
        vel, acc, jerk = self.vel_limit, self.acc_limit, self.jerk_limit
        error = target - self.angle
        want_rate = target_rate + math.copysign(
            min(self.pole * abs(error), math.sqrt(acc * abs(error))), error
        )
        want_rate = min(max(want_rate, -vel), vel)
        rate_error = want_rate - self.rate
        want_acc = target_acc + math.copysign(
            min(4.0 * self.pole * abs(rate_error), math.sqrt(jerk * abs(rate_error))), rate_error
        )
        want_acc = min(max(want_acc, -acc), acc)
        step = jerk * dt
        new_acc = self.acc + min(max(want_acc - self.acc, -step), step)
        new_rate = min(max(self.rate + 0.5 * (self.acc + new_acc) * dt, -vel), vel)
        self.angle += 0.5 * (self.rate + new_rate) * dt
        self.rate, self.acc = new_rate, new_acc
        return self.angle, self.rate, self.acc


class ArmStop:
    """The arm's acceleration brought to zero, one sample at a time.

    The jerk moves toward its goal at `snap` per second and eases back to zero in time for the
    acceleration to reach zero with it (the jerk-limited stop of a drive's ramp generator). The
    goal is the full jerk against the acceleration, so G stops rising within about jerk / snap
    seconds of the command and the tangential force goes (an abort). With `keep_g`, while the arm
    speeds up the goal is -2 w^3 instead, capped by the jerk limit: the constant-G deceleration
    (d/dt of w^4 + w'^2 = K is zero), so the arm trades its tangential force for radial force and
    settles on the radial curve of the G it had (a hold). Then the arm holds its speed.
    """

    def __init__(
        self, w: float, a: float, j: float, *, jerk: float, snap: float, keep_g: bool = False
    ) -> None:
        self.w, self.a = w, a
        self.j = min(max(j, -jerk), jerk)
        self.jerk, self.snap = jerk, snap
        self.keep_g = keep_g
        self.direction = 1.0 if a > 0.0 or (a == 0.0 and self.j > 0.0) else -1.0

    @property
    def stopped(self) -> bool:
        return self.a == 0.0 and self.j == 0.0

    def step(self, dt: float) -> tuple[float, float]:
        """Advance one sample; returns (speed, acceleration) at its end."""
        if self.stopped:
            return self.w, 0.0
        direction, j, a = self.direction, self.j, self.a
        easing = direction * j < 0.0 and direction * (a + j * abs(j) / (2.0 * self.snap)) <= 0.0
        full = self.jerk
        if self.keep_g and direction > 0.0:
            # Near rest 2 w^3 vanishes and the hold would take for ever; a tenth of the jerk limit
            # still ends it within a second, at the cost of a little G where there is little G.
            full = min(full, max(2.0 * self.w**3, 0.1 * self.jerk))
        goal = 0.0 if easing else -direction * full
        step = self.snap * dt
        j += min(max(goal - j, -step), step)
        new_a = a + j * dt
        if direction * new_a <= 0.0 and (easing or direction * j < 0.0):
            new_a, j = 0.0, 0.0
        self.w += 0.5 * (a + new_a) * dt
        self.a, self.j = new_a, j
        return self.w, self.a
