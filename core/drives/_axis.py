"""One simulated servo axis: set-point interpolation, the control cascade, monitors, CiA 402.

Per servo step (1 ms) in OPERATION_ENABLED:
  position loop   v_cmd = clamp(v_ff + Kp (p_ref - p_encoder), +-v_max)
  velocity PI     u = clamp(a_ff + Kv (v_cmd - v) + I, +-a_max * headroom),
                  I' = Kv * velocity_integral * (v_cmd - v), frozen while u is clamped and the
                  error pushes it further out (conditional integration, the anti-windup)
  current loop    tau a' + a = u, then the rigid axis integrates a (`LagPlant`, exact).
The set-point given at the start of each interpolation period is the one for its end; the axis
joins it to the previous one by a cubic Hermite segment whose velocity and acceleration are the
feed-forwards. The acceleration feed-forward is the segment's mean acceleration over the held
step advanced by the lag (a + tau * jerk), so the lagged actual acceleration lands on the plan.

Feedback: the position loop and the following-error monitor read the (load) encoder, which can be
frozen by fault injection; the velocity loop, the overspeed monitor and the brake ramp read the
motor-side velocity, and the position-limit monitor reads the travel switches (the true position).

`AxisDrive` is the mutable per-axis workspace (pinocchio's `Data`); its configuration comes from
the immutable `Axis` of the machine. `status()` gives an immutable snapshot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from core.drives._cia402 import (
    INJECTED_FAULTS,
    DriveCommandRefused,
    DriveState,
    Fault,
    FaultRecord,
    InjectedFault,
)
from core.drives._motion import LagPlant, StopRamp, hermite
from core.errors import InvalidInput, Issue
from core.machine import Axis

STANDSTILL_FRACTION = 1e-3
"""An axis is at standstill below this fraction of its max velocity (CiA 402 velocity threshold,
object 606Fh): `disable` needs it, and beyond a travel limit only motion outwards faster than it
trips the position-limit monitor (so that settling noise does not)."""

_OE = DriveState.OPERATION_ENABLED
_QS = DriveState.QUICK_STOP_ACTIVE
_FR = DriveState.FAULT_REACTION_ACTIVE
_FAULT = DriveState.FAULT
_POWERED = frozenset({_OE, _QS, _FR})


@dataclass(frozen=True, slots=True)
class AxisStatus:
    """Snapshot of one axis. Angles rad, rates rad/s, rad/s^2; t in s of drive time."""

    name: str
    state: DriveState
    t: float
    position: float
    velocity: float
    acceleration: float
    """Actual (lagged) acceleration."""
    position_feedback: float
    """What the encoder reports (differs from `position` only with a frozen encoder)."""
    position_reference: float
    """Interpolated set-point of the last servo step (the hold position in quick stop)."""
    following_error: float
    """position_reference - position_feedback of the last step under position control."""
    velocity_command: float
    integrator: float
    """Velocity-loop integral term, rad/s^2."""
    acceleration_command: float
    """Output of the velocity loop into the current loop (after the clamp), rad/s^2."""
    faults: tuple[FaultRecord, ...]
    injected: tuple[InjectedFault, ...]


class AxisDrive:
    """A simulated servo drive of one joint, stepped every servo period.

    Starts in SWITCH_ON_DISABLED at `position` (rad), at rest, brake holding.
    """

    __slots__ = (
        "_a",
        "_a_max",
        "_age",
        "_age_limit",
        "_decel",
        "_encoder",
        "_faults",
        "_fe",
        "_fe_limit",
        "_fe_steps",
        "_fe_window",
        "_h",
        "_hold",
        "_integ",
        "_jerk",
        "_ki_h",
        "_kp",
        "_kv",
        "_lead",
        "_lost",
        "_max",
        "_min",
        "_p",
        "_p_ref",
        "_period",
        "_plant",
        "_ramp",
        "_ramp_t",
        "_samples",
        "_sp_p",
        "_sp_v",
        "_state",
        "_t",
        "_u",
        "_v",
        "_v_cmd",
        "_v_max",
        "_v_still",
        "_v_trip",
        "axis",
    )

    def __init__(
        self,
        axis: Axis,
        *,
        servo_period_s: float,
        interpolation_period_s: float,
        position: float = 0.0,
    ) -> None:
        steps = round(interpolation_period_s / servo_period_s)
        if steps < 1 or abs(steps * servo_period_s - interpolation_period_s) > 1e-9:
            raise InvalidInput(
                f"{axis.name} drive",
                [
                    Issue(
                        "interpolation_period_s",
                        interpolation_period_s,
                        f"must be a whole multiple of the servo period {servo_period_s:g} s",
                    )
                ],
            )
        limits, gains = axis.limits_rad, axis.drive
        h = servo_period_s
        self.axis = axis
        self._h = h
        self._period = interpolation_period_s
        self._samples = tuple(j * h for j in range(steps))
        self._kp = gains.position_gain_1_s
        self._kv = gains.velocity_gain_1_s
        self._ki_h = gains.velocity_gain_1_s * gains.velocity_integral_1_s * h
        self._lead = 0.5 * h + gains.current_lag_s
        self._plant = LagPlant(gains.current_lag_s, h)
        self._v_max = limits.vel
        self._v_still = STANDSTILL_FRACTION * limits.vel
        self._a_max = limits.acc * gains.acc_headroom
        self._v_trip = limits.vel * gains.overspeed_factor
        self._min, self._max = limits.min, limits.max
        self._jerk = limits.jerk
        self._decel = math.radians(gains.quick_stop_decel_deg_s2)
        self._fe_window = math.radians(gains.following_error_window_deg)
        # Time-outs in whole servo steps, so that detection times are exact multiples of h.
        self._fe_limit = round(gains.following_error_timeout_s / h)
        self._age_limit = round(gains.setpoint_timeout_s / h)
        self._state = DriveState.SWITCH_ON_DISABLED
        self._t = 0.0
        self._p, self._v, self._a = float(position), 0.0, 0.0
        self._faults: list[FaultRecord] = []
        self._encoder: float | None = None
        self._lost = False
        self._ramp: StopRamp | None = None
        self._ramp_t = 0.0
        self._hold = self._p
        self._reset_loops()

    def _reset_loops(self) -> None:
        self._sp_p, self._sp_v = self._feedback(), 0.0
        self._p_ref = self._sp_p
        self._age = 0
        self._fe = 0.0
        self._fe_steps = 0
        self._v_cmd = 0.0
        self._u = 0.0
        self._integ = 0.0

    @property
    def name(self) -> str:
        return self.axis.name

    @property
    def state(self) -> DriveState:
        return self._state

    @property
    def t(self) -> float:
        """Drive time, s: servo steps taken x servo period."""
        return self._t

    @property
    def position(self) -> float:
        return self._p

    @property
    def velocity(self) -> float:
        return self._v

    @property
    def acceleration(self) -> float:
        return self._a

    @property
    def following_error(self) -> float:
        return self._fe

    @property
    def faults(self) -> tuple[FaultRecord, ...]:
        return tuple(self._faults)

    def status(self) -> AxisStatus:
        injected: list[InjectedFault] = []
        if any(f.fault is Fault.AXIS_FAULT for f in self._faults):
            injected.append("axis_fault")
        if self._encoder is not None:
            injected.append("frozen_encoder")
        if self._lost:
            injected.append("lost_setpoints")
        return AxisStatus(
            name=self.axis.name,
            state=self._state,
            t=self._t,
            position=self._p,
            velocity=self._v,
            acceleration=self._a,
            position_feedback=self._feedback(),
            position_reference=self._p_ref,
            following_error=self._fe,
            velocity_command=self._v_cmd,
            integrator=self._integ,
            acceleration_command=self._u,
            faults=tuple(self._faults),
            injected=tuple(injected),
        )

    # --- CiA 402 commands -------------------------------------------------------------------

    def enable(self) -> None:
        """Switch on and enable operation; the axis then follows set-points from where it is.

        From SWITCH_ON_DISABLED, READY_TO_SWITCH_ON, or QUICK_STOP_ACTIVE once it holds still
        (CiA 402 transitions 2+3+4, 3+4 and 16). The first set-point segment starts at the
        present position at rest, so the runner's next set-point should start there too.
        """
        state = self._state
        if state is _OE:
            return
        if state in (_FR, _FAULT):
            raise DriveCommandRefused(
                self.name, "enable", state, "a fault is latched: wait for FAULT, then fault_reset"
            )
        if state is _QS and self._ramp is not None:
            raise DriveCommandRefused(
                self.name, "enable", state, "still braking on the quick-stop ramp"
            )
        self._reset_loops()
        self._state = _OE

    def disable(self) -> None:
        """Power stage off, brake on: READY_TO_SWITCH_ON (CiA 402 shutdown, transitions 8/12).

        Only at standstill: a moving axis must be stopped first (`quick_stop`), since a disabled
        centrifuge axis would be left to the brake alone.
        """
        state = self._state
        if state in (DriveState.SWITCH_ON_DISABLED, DriveState.READY_TO_SWITCH_ON):
            return
        if state in (_FR, _FAULT):
            raise DriveCommandRefused(
                self.name, "disable", state, "a fault is latched: wait for FAULT, then fault_reset"
            )
        if self._ramp is not None or abs(self._v) > self._v_still:
            raise DriveCommandRefused(
                self.name,
                "disable",
                state,
                f"moving at {math.degrees(self._v):.3g} deg/s (standstill below "
                f"{math.degrees(self._v_still):.3g} deg/s): quick_stop first",
            )
        self._brake()
        self._state = DriveState.READY_TO_SWITCH_ON

    def quick_stop(self) -> None:
        """Leave the set-points and brake on the quick-stop ramp, then hold (CiA 402 option 6).

        Never refused: in any state other than OPERATION_ENABLED the axis is already stopping
        or at rest, and nothing changes.
        """
        if self._state is _OE:
            self._start_ramp()
            self._state = _QS

    def fault_reset(self) -> None:
        """FAULT -> SWITCH_ON_DISABLED (CiA 402 transition 15); repairs injected faults.

        Refused during the fault reaction; no effect in the other states. A condition that
        persists (say the axis stands beyond a travel limit) is detected again once the axis
        moves: the position-limit monitor only trips on motion outwards (faster than standstill),
        so the axis can be driven back in.
        """
        state = self._state
        if state is _FR:
            raise DriveCommandRefused(
                self.name, "fault_reset", state, "the fault reaction is still braking"
            )
        if state is not _FAULT:
            return
        self._faults.clear()
        self._encoder = None
        self._lost = False
        self._reset_loops()
        self._state = DriveState.SWITCH_ON_DISABLED

    def inject(self, fault: InjectedFault) -> None:
        """Inject a fault for a test (see `InjectedFault`)."""
        if fault == "axis_fault":
            self._fault(Fault.AXIS_FAULT, f"{self.name} axis fault (injected)")
        elif fault == "frozen_encoder":
            if self._encoder is None:
                self._encoder = self._p
        elif fault == "lost_setpoints":
            self._lost = True
        else:
            raise InvalidInput(
                "fault injection",
                [Issue("fault", fault, f"must be one of {', '.join(INJECTED_FAULTS)}")],
            )

    # --- stepping ---------------------------------------------------------------------------

    def tick(self, position: float | None, velocity: float | None) -> None:
        """One interpolation period: the set-point (rad, rad/s) for its end, or None for none.

        Without a set-point (or with lost set-points) the axis extrapolates the last one at
        constant velocity and faults once `setpoint_timeout_s` has passed since the last one.
        Outside OPERATION_ENABLED the set-point is ignored.
        """
        if self._state is not _OE:
            for _ in self._samples:
                self._step_stopping()
            return
        p0, v0 = self._sp_p, self._sp_v
        if position is None or velocity is None or self._lost:
            position, velocity = p0 + v0 * self._period, v0
        else:
            self._age = 0
        self._sp_p, self._sp_v = position, velocity
        c0, c1, c2, c3 = hermite(p0, v0, position, velocity, self._period)
        lead = self._lead
        for s in self._samples:
            if self._state is not _OE:
                self._step_stopping()
                continue
            if self._age > self._age_limit:
                self._fault(
                    Fault.SETPOINT_TIMEOUT,
                    f"{self.name} set-points missing for {self._age * self._h:.3f} s, longer "
                    f"than its {self.axis.drive.setpoint_timeout_s:g} s time-out",
                )
                self._step_stopping()
                continue
            self._age += 1
            self._follow(
                c0 + s * (c1 + s * (c2 + s * c3)),
                c1 + s * (2.0 * c2 + 3.0 * c3 * s),
                2.0 * c2 + 6.0 * c3 * (s + lead),
            )

    def servo_step(
        self, position: float, velocity_ff: float = 0.0, acceleration_ff: float = 0.0
    ) -> None:
        """One servo period with an explicit set-point, bypassing the interpolator (tests, tuning).

        `acceleration_ff` is held over the step as the feed-forward into the velocity loop's
        output. Counts as a fresh set-point. Outside OPERATION_ENABLED the set-point is ignored
        and the step does what the state does (brake, hold, or stand still).
        """
        if self._state is _OE:
            self._age = 0
            self._follow(position, velocity_ff, acceleration_ff)
        else:
            self._step_stopping()

    def _feedback(self) -> float:
        return self._p if self._encoder is None else self._encoder

    def _follow(self, p_ref: float, v_ff: float, a_ff: float) -> None:
        """Position loop with its following-error monitor, then the velocity loop."""
        e = p_ref - (self._p if self._encoder is None else self._encoder)
        self._p_ref = p_ref
        self._fe = e
        if abs(e) > self._fe_window:
            self._fe_steps += 1
            if self._fe_steps > self._fe_limit:
                self._fault(
                    Fault.FOLLOWING_ERROR,
                    f"{self.name} following error {math.degrees(abs(e)):.3g} deg beyond its "
                    f"{self.axis.drive.following_error_window_deg:g} deg window for "
                    f"{self.axis.drive.following_error_timeout_s:g} s",
                )
                self._step_stopping()
                return
        else:
            self._fe_steps = 0
        v_cmd = v_ff + self._kp * e
        if v_cmd > self._v_max:
            v_cmd = self._v_max
        elif v_cmd < -self._v_max:
            v_cmd = -self._v_max
        self._velocity_loop(v_cmd, a_ff)

    def _velocity_loop(self, v_cmd: float, a_ff: float) -> None:
        e = v_cmd - self._v
        u = a_ff + self._kv * e + self._integ
        if u > self._a_max:
            u = self._a_max
            if e < 0.0:
                self._integ += self._ki_h * e
        elif u < -self._a_max:
            u = -self._a_max
            if e > 0.0:
                self._integ += self._ki_h * e
        else:
            self._integ += self._ki_h * e
        self._v_cmd = v_cmd
        self._u = u
        self._p, self._v, self._a = self._plant.step(self._p, self._v, self._a, u)
        self._t += self._h
        v, p = self._v, self._p
        if abs(v) > self._v_trip:
            self._fault(
                Fault.OVERSPEED,
                f"{self.name} velocity {math.degrees(v):.4g} deg/s beyond its overspeed limit "
                f"{math.degrees(self._v_trip):.4g} deg/s ({self.axis.drive.overspeed_factor:g} x "
                f"{self.axis.max_vel_deg_s:g} deg/s)",
            )
        if (p > self._max and v > self._v_still) or (p < self._min and v < -self._v_still):
            self._fault(
                Fault.POSITION_LIMIT,
                f"{self.name} position {math.degrees(p):.4g} deg outside its range "
                f"{self.axis.min_deg:g} .. {self.axis.max_deg:g} deg",
            )

    def _step_stopping(self) -> None:
        """One servo step in any state but OPERATION_ENABLED."""
        ramp = self._ramp
        if ramp is None:
            if self._state is _QS:
                self._follow(self._hold, 0.0, 0.0)
            else:
                self._t += self._h  # power off, brake holding
            return
        t = self._ramp_t
        if t >= ramp.duration:
            self._ramp = None
            if self._state is _FR:
                self._brake()
                self._state = _FAULT
                self._t += self._h
            else:
                self._hold = self._feedback()
                self._follow(self._hold, 0.0, 0.0)
            return
        v_ref = ramp.at(t)[0]
        _, a_mid, jerk = ramp.at(t + 0.5 * self._h)
        self._ramp_t = t + self._h
        self._velocity_loop(v_ref, a_mid + self.axis.drive.current_lag_s * jerk)

    def _start_ramp(self) -> None:
        self._ramp = StopRamp.plan(self._v, self._a, decel=self._decel, jerk=self._jerk)
        self._ramp_t = 0.0

    def _brake(self) -> None:
        """Power stage off, holding brake on: the residual motion of the ramp's end is taken up."""
        self._v = self._a = 0.0
        self._u = self._v_cmd = self._integ = 0.0

    def _fault(self, fault: Fault, message: str) -> None:
        if any(record.fault is fault for record in self._faults):
            return
        self._faults.append(FaultRecord(self.name, fault, self._t, message))
        if self._state not in (_FR, _FAULT):
            self._state = _FR
            self._start_ramp()
