"""Closed-form motion primitives of one axis: set-point interpolation, the plant, the stop ramp.

Plain floats throughout: these run 1000 times a second per axis inside the real-time loop.
Units: rad, rad/s, rad/s^2, rad/s^3, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


def hermite(
    p0: float, v0: float, p1: float, v1: float, duration: float
) -> tuple[float, float, float, float]:
    """Cubic Hermite segment from (p0, v0) to (p1, v1) over `duration` seconds.

    Returns (c0, c1, c2, c3) of p(s) = c0 + c1 s + c2 s^2 + c3 s^3, s the time since the segment
    start. It reproduces any cubic exactly (the PVT interpolation of CiA 402's interpolated mode).
    """
    dp = p1 - p0
    c2 = (3.0 * dp - duration * (2.0 * v0 + v1)) / (duration * duration)
    c3 = (duration * (v0 + v1) - 2.0 * dp) / (duration * duration * duration)
    return p0, v0, c2, c3


@dataclass(frozen=True, slots=True)
class LagPlant:
    """A rigid axis whose actual acceleration follows the command through a first-order lag.

    tau a' + a = u (the current loop), v' = a, p' = v. `step` integrates this exactly over `dt`
    with u held, so nothing depends on an inner step size:
      a(t) = u + (a0 - u) e^(-t/tau)
      v(t) = v0 + u t + (a0 - u) tau (1 - e^(-t/tau))
      p(t) = p0 + v0 t + u t^2/2 + (a0 - u) tau (t - tau (1 - e^(-t/tau)))
    """

    lag_s: float
    dt: float
    _decay: float = field(init=False, repr=False)
    _to_v: float = field(init=False, repr=False)
    _to_p: float = field(init=False, repr=False)
    _half_dt2: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        tau, dt = self.lag_s, self.dt
        rise = -math.expm1(-dt / tau)  # 1 - e^(-dt/tau) without cancellation
        object.__setattr__(self, "_decay", 1.0 - rise)
        object.__setattr__(self, "_to_v", tau * rise)
        object.__setattr__(self, "_to_p", tau * (dt - tau * rise))
        object.__setattr__(self, "_half_dt2", 0.5 * dt * dt)

    def step(self, p: float, v: float, a: float, u: float) -> tuple[float, float, float]:
        """(p, v, a) after one step `dt` with the acceleration command `u` held."""
        gap = a - u
        return (
            p + v * self.dt + u * self._half_dt2 + gap * self._to_p,
            v + u * self.dt + gap * self._to_v,
            u + gap * self._decay,
        )


@dataclass(frozen=True, slots=True)
class StopRamp:
    """Jerk-limited ramp of the velocity from (v0, a0) to rest, deceleration at most `decel`.

    Three phases: the acceleration moves at the jerk limit to the peak deceleration, holds it, and
    returns to zero at the jerk limit, so velocity and acceleration arrive at zero together and
    the acceleration never steps. An acceleration already beyond `decel` in the braking direction
    is first brought back to it. From (v0, 0) with |v0| >= decel^2 / jerk the ramp lasts
    |v0| / decel + decel / jerk.
    """

    v0: float
    a0: float
    jerk1: float
    """Signed jerk of phase 1, rad/s^3."""
    t1: float
    a_peak: float
    """Signed acceleration held in phase 2, rad/s^2."""
    t2: float
    jerk3: float
    t3: float

    @classmethod
    def plan(cls, v0: float, a0: float, *, decel: float, jerk: float) -> StopRamp:
        """The time-optimal ramp under `decel` and `jerk` (both > 0)."""
        v_coast = v0 + a0 * abs(a0) / (2.0 * jerk)  # where the velocity ends if a0 ramps out now
        if v_coast == 0.0:
            return cls(v0, a0, 0.0, 0.0, a0, 0.0, -math.copysign(jerk, a0), abs(a0) / jerk)
        d = -1.0 if v_coast > 0.0 else 1.0  # the sign of the braking acceleration
        need = -d * v0  # velocity change wanted along d; may be < 0 when a0 must be undone first
        if d * a0 > decel:
            # Already braking harder than decel: ease off to it, hold, ramp out.
            t2 = (need - a0 * a0 / (2.0 * jerk)) / decel
            return cls(
                v0, a0, -d * jerk, (d * a0 - decel) / jerk, d * decel, t2, -d * jerk, decel / jerk
            )
        peak = decel
        t2 = (need - (2.0 * decel * decel - a0 * a0) / (2.0 * jerk)) / decel
        if t2 < 0.0:  # the velocity runs out before the deceleration reaches decel
            peak = math.sqrt(0.5 * a0 * a0 + jerk * need)
            t2 = 0.0
        return cls(v0, a0, d * jerk, (peak - d * a0) / jerk, d * peak, t2, -d * jerk, peak / jerk)

    @property
    def duration(self) -> float:
        return self.t1 + self.t2 + self.t3

    def at(self, t: float) -> tuple[float, float, float]:
        """(velocity, acceleration, jerk) `t` seconds after the ramp start; rest after its end."""
        if t < self.t1:
            return (
                self.v0 + t * (self.a0 + 0.5 * self.jerk1 * t),
                self.a0 + self.jerk1 * t,
                self.jerk1,
            )
        v = self.v0 + self.t1 * (self.a0 + 0.5 * self.jerk1 * self.t1)
        t -= self.t1
        if t < self.t2:
            return v + self.a_peak * t, self.a_peak, 0.0
        v += self.a_peak * self.t2
        t -= self.t2
        if t < self.t3:
            return (
                v + t * (self.a_peak + 0.5 * self.jerk3 * t),
                self.a_peak + self.jerk3 * t,
                self.jerk3,
            )
        return 0.0, 0.0, 0.0
