"""The runner: the run state machine and what the machine does every 5 ms tick.

States: idle -> running (phases spinup, profile, hold, abort, spindown) -> idle; estop and fault
wait for an explicit reset. Commands (start, hold, resume, abort, estop, reset) may come from any
thread: they are checked against the state at once (so a refusal is immediate and says why) and
applied by the loop at its next tick, so every transition happens between two ticks.

Each tick (`step`) picks the set-point for the end of the coming 5 ms, hands it to the simulated
drives, computes what the pilot feels from the drives' actual state, and publishes one telemetry
frame. The set-point comes from:
- the plan being played (a planned run, or a continuation spliced in);
- a brake (`core.replan.Brake`), computed sample by sample from the tick after hold or abort:
  an abort never waits for a planner;
- a held steady state (the arm turning at constant speed) while a continuation (the abort descent,
  a resume) is computed off the loop, to be spliced in at the first tick after it is ready;
- the E-stop reaction: the arm (and the SDT yaw) brake in their drives at the quick-stop
  deceleration while roll and pitch keep the pilot aligned with the live G vector.

A drive fault aborts the run if the arm drive is healthy, and otherwise gets the E-stop reaction;
either way the state becomes fault. Nothing here sleeps: `app.realtime` ticks it on a thread, and
`simulate` ticks it as fast as the CPU allows.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Literal

from app.fanout import FrameSource
from app.telemetry import Frame, RunState
from core import kinematics as kin
from core.arm import Tracker
from core.drives import Drives, DriveState, InjectedFault
from core.machine import Machine
from core.planner import (
    DEFAULT_SETTINGS,
    PROFILE,
    SPINDOWN,
    TRACK_SHARE,
    Plan,
    PlannerSettings,
    StartState,
)
from core.replan import Brake, Held, descent, resume, shifted
from core.trajectory import NO_SEGMENT, PHASES, Phase

Outcome = Literal["completed", "aborted", "estopped", "faulted"]
EventKind = Literal[
    "started", "held", "resumed", "aborted", "estopped", "faulted", "ended", "reset"
]


class RunRefused(RuntimeError):
    """A command that cannot be carried out in the present state; nothing changed."""


@dataclass(frozen=True)
class RunEvent:
    """Something that happened to a run, for the log and the run record."""

    kind: EventKind
    t: float
    run_id: int | None
    by: str = ""
    reason: str = ""
    outcome: Outcome | None = None
    wall: float = field(default_factory=time.time)
    """Unix time at which the loop made the event, s."""


@dataclass(frozen=True)
class RunInfo:
    run_id: int | None
    trainee: str
    profile: str
    started_by: str


@dataclass
class _Command:
    name: str
    by: str
    reason: str = ""
    plan: Plan | None = None
    info: RunInfo | None = None


Mode = Literal["idle", "plan", "brake", "steady", "estop"]

REST_RAD_S = 1e-6
"""Arm speed below which the arm counts as at rest, rad/s."""


@dataclass
class _Run:
    """What the loop knows about the run in progress."""

    info: RunInfo
    plan: Plan
    """The plan being played, or the last one (whose command a resume continues)."""
    k: int = 0
    aborting: bool = False
    holding: bool = False
    hold_profile_time: float = 0.0
    outcome: Outcome = "completed"
    fault: bool = False
    brake: Brake | None = None
    steady: Held | None = None
    pending: Future | None = None
    pending_kind: str = ""
    gy: float = 0.0
    gx: float = 0.0
    alarms: list[str] = field(default_factory=list)


class Runner(FrameSource):
    """The run state machine over one set of simulated drives, publishing a frame every tick.
    Not thread-safe except for the command methods, `latest` and the consumers' connections:
    `step` belongs to one thread."""

    def __init__(
        self,
        machine: Machine,
        *,
        settings: PlannerSettings = DEFAULT_SETTINGS,
        replan_inline: bool = False,
    ) -> None:
        super().__init__()
        self.machine = machine
        self.settings = settings
        self.dt = machine.interpolation_period_s
        self.drives = Drives(machine)
        self.drives.enable()
        self._lock = threading.Lock()
        self._commands: deque[_Command] = deque()
        self._state: RunState = "idle"
        self._mode: Mode = "idle"
        self._run: _Run | None = None
        self._t = 0.0
        self._seq = 0
        status = self.drives.status()
        self._q_cmd = list(status.q)
        self._dq_cmd = [0.0] * machine.n_axes
        self._ddq_cmd = [0.0] * machine.n_axes
        self._phase: Phase | None = None
        self._segment = NO_SEGMENT
        self._g_cmd: float | None = None
        self._faults_seen: set[tuple[str, str]] = set()
        self._estop_trackers: dict[int, Tracker] = {}
        self._estop_target: tuple[float, float] = (0.0, 0.0)
        self._external_alarms: dict[str, str] = {}
        self._failed: str | None = None
        """Why the runner's own logic failed; once set, every tick is a fail-safe tick."""
        self._replan_inline = replan_inline
        self._executor = None if replan_inline else ThreadPoolExecutor(1, "replan")

    # Observation and wiring.

    @property
    def state(self) -> RunState:
        return self._state

    @property
    def run_info(self) -> RunInfo | None:
        run = self._run
        return run.info if run else None

    def position(self) -> tuple[float, ...]:
        """The drives' actual joint positions, rad: where a new plan must start."""
        return tuple(self.drives.status().q)

    def set_alarm(self, key: str, text: str | None) -> None:
        """An alarm from outside the loop (storage, watchdog), in every frame until cleared."""
        alarms = dict(self._external_alarms)
        if text is None:
            alarms.pop(key, None)
        else:
            alarms[key] = text
        self._external_alarms = alarms

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)

    # Commands: checked now, applied at the next tick.

    def start(
        self, plan: Plan, *, run_id: int | None = None, trainee: str = "", by: str = "instructor"
    ) -> None:
        """Start a planned run. Refused unless idle, with a feasible plan that starts where the
        machine is (plan it from `position()`)."""
        if not plan.feasible:
            raise RunRefused(f"the plan has {len(plan.violations)} violation(s); it cannot be run")
        if plan.machine != self.machine:
            raise RunRefused(f"the plan is for {plan.machine.name}, this is {self.machine.name}")
        here = self.position()
        first = plan.trajectory.q[0]
        off = max(abs(a - b) for a, b in zip(first, here, strict=True))
        if off > 1e-6:
            raise RunRefused(
                f"the plan starts {math.degrees(off):.4f} deg away from where the machine is; "
                "plan it from the machine's present position"
            )
        info = RunInfo(
            run_id=run_id,
            trainee=trainee,
            profile=plan.profile.name if plan.profile else "",
            started_by=by,
        )
        with self._lock:
            if self._state != "idle" or any(c.name == "start" for c in self._commands):
                raise RunRefused(f"a run can only start when idle; the machine is {self._state}")
            self._commands.append(_Command("start", by, plan=plan, info=info))

    def hold(self, *, by: str = "instructor") -> None:
        """Keep the present G until resume. Refused outside spin-up and the profile, and while
        aborting."""
        with self._lock:
            run = self._run
            ok = (
                self._state == "running"
                and run is not None
                and not run.aborting
                and not run.holding
                and self._phase in ("spinup", "profile")
            )
            if not ok:
                raise RunRefused(
                    f"hold is possible during spin-up or the profile; now {self._describe()}"
                )
            self._commands.append(_Command("hold", by))

    def resume(self, *, by: str = "instructor") -> None:
        """Continue the profile after a hold."""
        with self._lock:
            run = self._run
            if self._state != "running" or run is None or not run.holding or run.aborting:
                raise RunRefused(f"there is no hold to resume; now {self._describe()}")
            self._commands.append(_Command("resume", by))

    def abort(self, reason: str, *, by: str) -> bool:
        """Abort the run: never refused. Returns False when there is no run to abort."""
        with self._lock:
            if self._state != "running":
                return False
            self._commands.append(_Command("abort", by, reason=reason))
            return True

    def estop(self, *, by: str, reason: str = "emergency stop") -> None:
        """Emergency stop: never refused, also when idle."""
        with self._lock:
            self._commands.append(_Command("estop", by, reason=reason))

    def reset(self, *, by: str = "instructor") -> None:
        """Leave estop or fault once the arm is at rest."""
        with self._lock:
            if self._failed is not None:
                raise RunRefused(f"{self._failed}; restart the console")
            if self._state not in ("estop", "fault"):
                raise RunRefused(f"reset is for estop and fault; the machine is {self._state}")
            status = self.drives.status()
            if abs(status.dq[0]) > REST_RAD_S:
                raise RunRefused("the arm is still turning; reset when it is at rest")
            if DriveState.FAULT_REACTION_ACTIVE in status.states:
                raise RunRefused("a drive is still braking on its fault reaction; wait for it")
            self._commands.append(_Command("reset", by))

    def inject_fault(self, axis: int | str, fault: InjectedFault) -> None:
        """Test hook: make a drive fail (see core.drives)."""
        with self._lock:
            self._commands.append(_Command("inject", "test", reason=f"{axis}:{fault}"))

    def _describe(self) -> str:
        run = self._run
        if self._state != "running" or run is None:
            return self._state
        what = "holding" if run.holding else "aborting" if run.aborting else self._phase
        return f"running ({what})"

    # The tick.

    def step(self) -> Frame:
        """One interpolation period: commands, set-point, drives, felt state, frame.

        Never raises: an error in the runner's own logic is a fault like any other. Every drive
        then brakes on its quick-stop ramp and the machine waits in fault for a reset (`_failsafe`).
        """
        try:
            if self._failed is None:
                return self._step()
        except Exception as exc:  # a loop that dies stops nothing: brake instead
            self._failed = f"internal error, all drives quick-stopped: {type(exc).__name__}: {exc}"
            self.drives.quick_stop()
            self._state = "fault"
            self._mode = "idle"
            run, self._run = self._run, None
            if run is not None:
                self._tell(RunEvent("faulted", self._t, run.info.run_id, "runner", self._failed))
                self._tell(RunEvent("ended", self._t, run.info.run_id, outcome="faulted"))
        return self._failsafe()

    def _failsafe(self) -> Frame:
        """A tick with every drive braking or stopped, reporting the error that caused it."""
        status = self.drives.tick()
        felt = kin.felt_state(self.machine, status.q, status.dq, status.ddq)
        frame = Frame(
            seq=self._seq,
            t=self._t,
            state="fault",
            phase="estop",
            segment=NO_SEGMENT,
            g_cmd=None,
            g=felt.g,
            gx=felt.gx,
            gy=felt.gy,
            gz=felt.gz,
            q_cmd=tuple(status.q),
            q=tuple(status.q),
            dq=tuple(status.dq),
            ddq=tuple(status.ddq),
            w=(felt.wx, felt.wy, felt.wz),
            coupling=(felt.cx, felt.cy, felt.cz),
            alarms=(str(self._failed), *(str(f) for f in status.faults)),
            wall=time.time(),
        )
        self._seq += 1
        self._t += self.dt
        self._publish(frame)
        return frame

    def _step(self) -> Frame:
        with self._lock:
            commands = list(self._commands)
            self._commands.clear()
        for command in commands:
            self._apply(command)
        self._advance()
        status = self.drives.tick(self._q_cmd, self._dq_cmd)
        self._watch_faults(status)
        if self._mode == "estop":
            self._estop_follow(status)
        felt = kin.felt_state(self.machine, status.q, status.dq, status.ddq)
        alarms = tuple(
            [str(f) for f in status.faults]
            + (self._run.alarms if self._run else [])
            + list(self._external_alarms.values())
        )
        frame = Frame(
            seq=self._seq,
            t=self._t,
            state=self._state,
            phase=self._phase,
            segment=self._segment,
            g_cmd=self._g_cmd,
            g=felt.g,
            gx=felt.gx,
            gy=felt.gy,
            gz=felt.gz,
            q_cmd=tuple(self._q_cmd),
            q=tuple(status.q),
            dq=tuple(status.dq),
            ddq=tuple(status.ddq),
            w=(felt.wx, felt.wy, felt.wz),
            coupling=(felt.cx, felt.cy, felt.cz),
            alarms=alarms,
            wall=time.time(),
        )
        self._seq += 1
        self._publish(frame)
        self._finish_if_done(status)
        return frame

    # Commands at the tick.

    def _apply(self, command: _Command) -> None:
        name = command.name
        run = self._run
        if name == "start" and self._state == "idle" and command.plan is not None:
            self._begin(command.plan, command.info)
        elif name == "hold" and run is not None and self._mode == "plan" and not run.aborting:
            run.holding = True
            run.hold_profile_time = float(run.plan.trajectory.t[run.k]) - run.plan.profile_start
            self._brake_from_plan(run, keep_g=True)
            self._emit("held", by=command.by)
        elif name == "resume" and run is not None and run.holding and not run.aborting:
            self._when_steady(run, "resume")
            self._emit("resumed", by=command.by)
        elif name == "abort" and run is not None and self._state == "running":
            self._abort(run, reason=command.reason, by=command.by)
        elif name == "estop":
            self._estop(reason=command.reason, by=command.by, state="estop")
        elif name == "reset" and self._state in ("estop", "fault"):
            self._reset(by=command.by)
        elif name == "inject":
            axis, fault = command.reason.split(":")
            self.drives.inject(int(axis) if axis.isdigit() else axis, fault)  # type: ignore[arg-type]

    def _begin(self, plan: Plan, info: RunInfo | None) -> None:
        assert info is not None
        self._run = _Run(info=info, plan=plan)
        self._state = "running"
        self._mode = "plan"
        self._t = float(plan.trajectory.t[0])
        self._emit("started", by=info.started_by)

    def _abort(self, run: _Run, *, reason: str, by: str) -> None:
        if run.aborting:
            return
        run.aborting = True
        run.outcome = "aborted"
        self._emit("aborted", by=by, reason=reason)
        if self._mode == "plan" and self._phase == "spindown":
            return  # already on the way to rest
        if self._mode == "plan":
            self._brake_from_plan(run, keep_g=False)
        self._when_steady(run, "descent")

    def _brake_from_plan(self, run: _Run, *, keep_g: bool) -> None:
        """Replace the plan by a brake from the last commanded sample."""
        plan, k = run.plan, run.k
        traj = plan.trajectory
        dw = traj.ddq[: k + 1, 0]
        jerk = (dw[-1] - dw[-2]) / self.dt if len(dw) > 1 else 0.0
        run.gy = float(plan.extras["gy"][k]) if "gy" in plan.extras else 0.0
        run.gx = float(plan.extras["gx"][k]) if "gx" in plan.extras else 0.0
        start = StartState(q=tuple(self._q_cmd), dq=tuple(self._dq_cmd), ddq=tuple(self._ddq_cmd))
        run.brake = Brake(
            self.machine,
            start,
            arm_jerk=float(jerk),
            gy=run.gy,
            gx=run.gx,
            keep_g=keep_g,
            settings=self.settings,
        )
        self._mode = "brake"

    def _when_steady(self, run: _Run, kind: str) -> None:
        """Ask for a continuation (descent or resume) from the held state, now if the machine is
        steady already, else as soon as the brake has settled."""
        run.pending_kind = kind
        run.pending = None
        if self._mode == "steady":
            self._request(run)

    def _request(self, run: _Run) -> None:
        held = run.steady
        assert held is not None
        if run.pending_kind == "descent":
            assert run.info is not None
            baseline = run.plan.profile.baseline_g if run.plan.profile else 1.0

            def job() -> Plan:
                return descent(self.machine, held, baseline_g=baseline, settings=self.settings)

        else:
            plan, when = run.plan, run.hold_profile_time

            def job() -> Plan:
                return resume(plan, held, profile_time=when, settings=self.settings)

        if self._executor is None:
            done: Future = Future()
            done.set_result(job())
            run.pending = done
        else:
            run.pending = self._executor.submit(job)

    # Set-points.

    def _advance(self) -> None:
        """Set-point for the end of this tick, and the labels of the frame."""
        run = self._run
        if self._mode == "estop":
            # The set-points were made after the last tick from the live state (_estop_follow).
            self._phase, self._segment, self._g_cmd = "estop", NO_SEGMENT, None
            self._t += self.dt
            return
        if self._mode == "idle" or run is None:
            self._dq_cmd = [0.0] * self.machine.n_axes
            self._ddq_cmd = [0.0] * self.machine.n_axes
            self._phase, self._segment, self._g_cmd = None, NO_SEGMENT, None
            self._t = 0.0
            return
        self._t += self.dt
        if self._mode == "plan":
            traj = run.plan.trajectory
            if run.k + 1 < len(traj):
                run.k += 1
                self._q_cmd = list(map(float, traj.q[run.k]))
                self._dq_cmd = list(map(float, traj.dq[run.k]))
                self._ddq_cmd = list(map(float, traj.ddq[run.k]))
                self._label(PHASES[int(traj.phase[run.k])], int(traj.segment[run.k]))
                g_cmd = traj.g_cmd[run.k]
                self._g_cmd = float(g_cmd) if traj.phase[run.k] == PROFILE else None
            return
        if self._mode == "brake":
            assert run.brake is not None
            q, dq, ddq = run.brake.step()
            self._q_cmd, self._dq_cmd, self._ddq_cmd = list(q), list(dq), list(ddq)
            self._label("abort" if run.aborting else "hold", self._segment)
            self._g_cmd = None
            if run.brake.steady:
                run.steady = Held(
                    start=StartState(q=q, dq=dq, ddq=ddq), t=self._t, gy=run.gy, gx=run.gx
                )
                run.brake = None
                self._mode = "steady"
                if run.pending_kind:
                    self._request(run)
            return
        # Steady: the arm turns on at constant speed until a continuation is ready.
        self._q_cmd[0] += self._dq_cmd[0] * self.dt
        self._label("abort" if run.aborting else "hold", self._segment)
        if run.pending is not None and run.pending.done():
            self._splice(run, run.pending.result())

    def _label(self, phase: Phase, segment: int) -> None:
        self._phase = phase
        self._segment = segment if phase in ("profile", "hold") else NO_SEGMENT

    def _splice(self, run: _Run, plan: Plan) -> None:
        held = run.steady
        assert held is not None
        late = self._t - held.t
        plan = shifted(plan, dt=late, arm_angle=self._q_cmd[0] - held.start.q[0])
        run.plan, run.k = plan, 0
        run.pending, run.pending_kind, run.steady = None, "", None
        run.holding = False
        self._mode = "plan"
        traj = plan.trajectory
        self._q_cmd = list(map(float, traj.q[0]))

    # Faults and the E-stop reaction.

    def _watch_faults(self, status) -> None:
        new = [f for f in status.faults if (f.axis, f.fault.name) not in self._faults_seen]
        if not new:
            return
        for f in new:
            self._faults_seen.add((f.axis, f.fault.name))
        message = "; ".join(str(f) for f in new)
        arm_failed = any(f.axis == self.machine.axis_names[0] for f in status.faults)
        if arm_failed:
            self._estop(reason=f"drive fault: {message}", by="drive", state="fault")
            return
        run = self._run
        self._emit("faulted", by="drive", reason=message)
        if self._state == "running" and run is not None:
            run.fault = True
            run.outcome = "faulted"
            run.alarms.append(f"drive fault: {message}")
            if not run.aborting:
                self._abort(run, reason=f"drive fault: {message}", by="drive")
                run.outcome = "faulted"
        elif self._state == "idle":
            self._state = "fault"

    def _estop(self, *, reason: str, by: str, state: Literal["estop", "fault"]) -> None:
        run = self._run
        if run is not None and self._state == "running":
            run.outcome = "estopped" if state == "estop" else "faulted"
        if self._mode == "estop":
            if state == "fault":
                self._state = "fault"
            return
        self._emit("estopped" if state == "estop" else "faulted", by=by, reason=reason)
        self._state = state
        self._mode = "estop"
        if run is not None and run.pending is not None:
            run.pending.cancel()
        self.drives.quick_stop(0)
        if self.machine.has_yaw:
            self.drives.quick_stop("yaw")
        status = self.drives.status()
        limits = {i: self.machine.axes[i].limits_rad for i in self._gimbals()}
        self._estop_trackers = {
            i: Tracker(
                angle=status.q[i],
                rate=status.dq[i],
                acc=status.ddq[i],
                vel_limit=TRACK_SHARE * lim.vel,
                acc_limit=TRACK_SHARE * lim.acc,
                jerk_limit=TRACK_SHARE * lim.jerk,
                pole=self.settings.brake_track_pole,
            )
            for i, lim in limits.items()
        }
        self._estop_target = tuple(status.q[i] for i in self._gimbals())

    def _gimbals(self) -> tuple[int, int]:
        return self.machine.index("roll"), self.machine.index("pitch")

    def _estop_follow(self, status) -> None:
        """Set-points for the next tick: roll and pitch toward the live G vector, the braking
        axes where they are."""
        yaw = status.q[self.machine.index("yaw")] if self.machine.has_yaw else 0.0
        gx0, gy0 = kin.arm_frame_g(self.machine.a1, status.dq[0], status.ddq[0])
        roll, pitch = kin.gimbal_angles(gx0, gy0, 0.0, 0.0, yaw=yaw, previous=self._estop_target)
        self._estop_target = (float(roll), float(pitch))
        q = list(status.q)
        dq = [0.0] * self.machine.n_axes
        for index, target in zip(self._gimbals(), self._estop_target, strict=True):
            angle, rate, _ = self._estop_trackers[index].step(target, self.dt)
            q[index], dq[index] = angle, rate
        self._q_cmd, self._dq_cmd = q, dq

    def _reset(self, *, by: str) -> None:
        self.drives.fault_reset()
        self.drives.enable()
        status = self.drives.status()
        self._q_cmd = list(status.q)
        self._dq_cmd = [0.0] * self.machine.n_axes
        self._ddq_cmd = [0.0] * self.machine.n_axes
        self._faults_seen.clear()
        self._state = "idle"
        self._mode = "idle"
        self._emit("reset", by=by)

    # End of a run.

    def _finish_if_done(self, status) -> None:
        """A run ends with the arm at rest: at the end of its plan, or after an E-stop."""
        run = self._run
        if run is None or abs(status.dq[0]) > REST_RAD_S:
            return
        if self._mode == "estop":
            self._end(run)
            return
        traj = run.plan.trajectory
        if self._mode == "plan" and run.k + 1 >= len(traj) and traj.phase[run.k] == SPINDOWN:
            self._end(run)
            self._state = "fault" if run.fault else "idle"
            self._mode = "idle"

    def _end(self, run: _Run) -> None:
        if run.pending is not None:
            run.pending.cancel()
        self._emit("ended", outcome=run.outcome)
        self._run = None

    def _emit(
        self,
        kind: EventKind,
        *,
        by: str = "",
        reason: str = "",
        outcome: Outcome | None = None,
    ) -> None:
        run = self._run
        event = RunEvent(
            kind=kind,
            t=self._t,
            run_id=run.info.run_id if run else None,
            by=by,
            reason=reason,
            outcome=outcome,
        )
        self._tell(event)
