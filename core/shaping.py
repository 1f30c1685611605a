"""Corner rounding of a piecewise-linear command (G, or Gy and Gx).

A profile's G(t) is piecewise linear: each change of onset rate is a corner, and an exact arm at a
corner has unbounded jerk (w' grows like sqrt(t) from a plateau; PHYSICS.md). Each corner's kink is
replaced by a blend of the onset rate over a width Tb centred on the corner:

    G_ref(t) = G(t) + sum_c dn_c Tb_c phi((t - t_c) / Tb_c),    phi(x) = srelu(x) - max(x, 0),

where dn_c is the change of rate at corner c and srelu the ramp max(x, 0) whose slope follows the
quintic smoothstep S(y) = 10 y^3 - 15 y^4 + 6 y^5, y = x + 1/2, over |x| < 1/2.

PHYSICS.md blends with a raised cosine. That leaves a step in the third derivative of G at the
blend's ends, which the exact arm turns into a step of its snap and so an impulse in the gimbals'
jerk (pitch carries the tangential force, and on a yawed SDT gondola roll does). With the
smoothstep, G and its first three derivatives are continuous. The largest deviation, at the
corner, is 5/64 dn Tb = 0.078 dn Tb (0.091 for the raised cosine) and the peak second derivative
is 1.875 dn / Tb (1.571): at equal deviation the two bend equally hard. Blends of nearby corners
add, which keeps G_ref smooth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEVIATION_PER_RATE_WIDTH = 5.0 / 64.0
"""|G_ref - G| at a corner divided by |dn| Tb: the integral of S over its first half."""


def _blend(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """phi(x) = srelu(x) - relu(x), and its first two derivatives, for |x| < 1/2 (0 outside)."""
    inside = np.abs(x) < 0.5
    y = np.where(inside, x + 0.5, 0.0)
    srelu = y**4 * (2.5 - 3.0 * y + y * y)
    rate = y**3 * (10.0 - 15.0 * y + 6.0 * y * y)
    curvature = 30.0 * y * y * (1.0 - y) ** 2
    relu_rate = (x >= 0.0).astype(float)
    phi = np.where(inside, srelu - np.maximum(x, 0.0), 0.0)
    dphi = np.where(inside, rate - relu_rate, 0.0)
    ddphi = np.where(inside, curvature, 0.0)
    return phi, dphi, ddphi


@dataclass(frozen=True)
class Corner:
    """A change of rate `dn` (units/s) at time `t`, rounded over `width` seconds."""

    t: float
    dn: float
    width: float
    interval: int
    """Index of the piecewise interval that starts at this corner."""

    @property
    def deviation(self) -> float:
        """Largest |G_ref - G| the rounding costs at this corner."""
        return DEVIATION_PER_RATE_WIDTH * abs(self.dn) * self.width


@dataclass(frozen=True)
class RoundedCommand:
    """A piecewise-linear command with its corners rounded; constant before and after the knots."""

    t: np.ndarray
    value: np.ndarray
    corners: tuple[Corner, ...]

    def raw(self, times: np.ndarray) -> np.ndarray:
        """The command as written (piecewise linear)."""
        return np.interp(times, self.t, self.value)

    def __call__(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rounded command and its first two time derivatives at `times` (any 1-D array).

        Only samples within a corner's blend are touched by it, so a table of many points costs
        what its blends cover, not points x samples.
        """
        times = np.asarray(times, dtype=float)
        value = np.interp(times, self.t, self.value)
        slopes = np.diff(self.value) / np.diff(self.t) if len(self.t) > 1 else np.zeros(0)
        interval = np.clip(np.searchsorted(self.t, times, side="right") - 1, -1, len(slopes))
        padded = np.concatenate(([0.0], slopes, [0.0]))
        rate = padded[interval + 1]
        curvature = np.zeros_like(times)
        if self.corners:
            c_t = np.array([c.t for c in self.corners])
            c_w = np.array([c.width for c in self.corners])
            c_dn = np.array([c.dn for c in self.corners])
            lo = np.searchsorted(times, c_t - 0.5 * c_w, side="right")
            hi = np.searchsorted(times, c_t + 0.5 * c_w, side="left")
            counts = hi - lo
            which = np.repeat(np.arange(len(c_t)), counts)
            starts = np.repeat(lo - np.concatenate(([0], np.cumsum(counts)[:-1])), counts)
            idx = np.arange(counts.sum()) + starts
            x = (times[idx] - c_t[which]) / c_w[which]
            phi, dphi, ddphi = _blend(x)
            np.add.at(value, idx, c_dn[which] * c_w[which] * phi)
            np.add.at(rate, idx, c_dn[which] * dphi)
            np.add.at(curvature, idx, c_dn[which] * ddphi / c_w[which])
        return value, rate, curvature

    def near_corner(self, times: np.ndarray, *, half_window: float) -> np.ndarray:
        """Mask of samples within `half_window` of any corner."""
        times = np.asarray(times, dtype=float)
        mask = np.zeros(times.shape, dtype=bool)
        for corner in self.corners:
            mask |= np.abs(times - corner.t) <= half_window
        return mask


def round_corners(
    t: np.ndarray,
    value: np.ndarray,
    *,
    max_deviation: float,
    max_width: float,
    min_slope_change: float = 1e-12,
) -> RoundedCommand:
    """Round every corner of the piecewise-linear command (t, value), held constant outside.

    Each corner gets the widest blend whose deviation stays within `max_deviation` and whose width
    stays within `max_width` (the gentlest rounding the deviation allows; widths are per corner).
    The first and last knots are corners too when the command ramps there.
    """
    t = np.asarray(t, dtype=float)
    value = np.asarray(value, dtype=float)
    slopes = np.diff(value) / np.diff(t) if len(t) > 1 else np.zeros(0)
    padded = np.concatenate(([0.0], slopes, [0.0]))
    corners = []
    for i, knot in enumerate(t):
        dn = float(padded[i + 1] - padded[i])
        if abs(dn) <= min_slope_change:
            continue
        width = min(max_width, max_deviation / (DEVIATION_PER_RATE_WIDTH * abs(dn)))
        corners.append(Corner(t=float(knot), dn=dn, width=width, interval=i))
    return RoundedCommand(t=t, value=value, corners=tuple(corners))
