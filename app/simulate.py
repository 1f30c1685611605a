"""Flying a plan through the runner and the simulated drives without sleeping (`centrifuge
simulate`): the same state machine and drives as the console, as fast as the CPU allows."""

from __future__ import annotations

import io
import time
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict

from app.runner import REST_RAD_S, RunEvent, Runner
from app.telemetry import Frame
from core.drives import InjectedFault
from core.planner import Plan
from core.trajectory import write_csv


@dataclass(frozen=True)
class Injection:
    """A drive fault to inject at run time `t` (s)."""

    t: float
    axis: int | str
    fault: InjectedFault


@dataclass(frozen=True)
class Simulation:
    frames: list[Frame]
    events: list[RunEvent]
    final_state: str
    cpu_s: float


class SimulationSummary(BaseModel):
    """What the drives did, in numbers (the JSON of `centrifuge simulate --json`)."""

    model_config = ConfigDict(frozen=True)

    profile: str
    machine: str
    outcome: str | None
    final_state: str
    duration_s: float
    peak_g: float
    max_g_error_in_profile: float
    max_abs_gy: float
    max_abs_gx: float
    faults: list[str]
    events: list[str]
    cpu_us_per_tick: float


def simulate(
    plan: Plan,
    *,
    abort_at: float | None = None,
    estop_at: float | None = None,
    injections: tuple[Injection, ...] = (),
    settle_s: float = 60.0,
) -> Simulation:
    """Start `plan` on a fresh runner and tick until the run has ended and the arm is at rest.

    abort_at / estop_at: run times (s) at which the instructor aborts or presses the E-stop (the
    first tick at or after them). `settle_s` bounds the ticks after the plan's own length.
    """
    runner = Runner(plan.machine, replan_inline=True)
    events: list[RunEvent] = []
    runner.on_event(events.append)
    runner.start(plan, run_id=None, trainee="simulation", by="simulate")
    frames: list[Frame] = []
    limit = len(plan.trajectory) + round(settle_s / runner.dt)
    pending = sorted(injections, key=lambda i: i.t)
    aborted = estopped = False
    start = time.perf_counter()
    for _ in range(limit):
        frame = runner.step()
        frames.append(frame)
        if abort_at is not None and not aborted and frame.t >= abort_at:
            aborted = True
            runner.abort("simulated abort", by="simulate")
        if estop_at is not None and not estopped and frame.t >= estop_at:
            estopped = True
            runner.estop(by="simulate")
        while pending and frame.t >= pending[0].t:
            injection = pending.pop(0)
            runner.inject_fault(injection.axis, injection.fault)
        ended = any(e.kind == "ended" for e in events)
        if ended and runner.state != "running" and abs(frame.dq[0]) <= REST_RAD_S:
            break
    cpu = time.perf_counter() - start
    runner.close()
    return Simulation(frames=frames, events=events, final_state=runner.state, cpu_s=cpu)


def summarize(plan: Plan, sim: Simulation) -> SimulationSummary:
    frames = sim.frames
    g = np.array([f.g for f in frames])
    in_profile = np.array([f.phase == "profile" for f in frames])
    g_cmd = np.array([np.nan if f.g_cmd is None else f.g_cmd for f in frames])
    ended = [e for e in sim.events if e.kind == "ended"]
    return SimulationSummary(
        profile=plan.profile.name if plan.profile else "",
        machine=plan.machine.name,
        outcome=ended[-1].outcome if ended else None,
        final_state=sim.final_state,
        duration_s=frames[-1].t if frames else 0.0,
        peak_g=float(g.max(initial=0.0)),
        max_g_error_in_profile=float(np.max(np.abs(g - g_cmd)[in_profile], initial=0.0)),
        max_abs_gy=float(np.max(np.abs([f.gy for f in frames]), initial=0.0)),
        max_abs_gx=float(np.max(np.abs([f.gx for f in frames]), initial=0.0)),
        faults=sorted({a for f in frames for a in f.alarms}),
        events=[
            f"{e.t:.3f} s {e.kind}"
            + (f" ({e.outcome})" if e.outcome else "")
            + (f": {e.reason}" if e.reason else "")
            for e in sim.events
        ],
        cpu_us_per_tick=sim.cpu_s / max(len(frames), 1) * 1e6,
    )


def frames_csv(plan: Plan, frames: list[Frame]) -> str:
    """The trajectory CSV of DESIGN.md with the drives' actual values and q1_cmd..qN_cmd."""
    buf = io.StringIO()
    write_csv(
        buf,
        plan.machine,
        t=np.array([f.t for f in frames]),
        phase=[f.phase or "idle" for f in frames],
        segment=np.array([f.segment for f in frames]),
        g_cmd=np.array([np.nan if f.g_cmd is None else f.g_cmd for f in frames]),
        q=np.array([f.q for f in frames]),
        dq=np.array([f.dq for f in frames]),
        ddq=np.array([f.ddq for f in frames]),
        q_cmd=np.array([f.q_cmd for f in frames]),
        felt=np.array([(f.gx, f.gy, f.gz) for f in frames]),
        omega=np.array([f.w for f in frames]),
        g=np.array([f.g for f in frames]),
    )
    return buf.getvalue()
