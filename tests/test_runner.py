"""The runner with the simulated drives: built-in profiles, aborts, E-stops, faults, states."""

from __future__ import annotations

import gc
import math
import os
import time
import weakref

import numpy as np
import pytest

from app import realtime
from app.realtime import RT_PRIORITY, RealtimeLoop
from app.runner import Runner, RunRefused
from app.simulate import Injection, simulate
from core.drives import DriveState
from core.library import builtin, builtin_ids
from core.machine import load_machine
from core.planner import plan
from core.report import preflight

CFS = load_machine("cfs")
SDT = load_machine("sdt")
ROR9 = builtin("ror-9g")
ROR9_PLAN = plan(ROR9, CFS)
RNG = np.random.default_rng(7)


def machine_of(profile):
    return SDT if profile.machine == "sdt" else CFS


def series(frames, name):
    return np.array([getattr(f, name) for f in frames], dtype=float)


def assert_rates_within_limits(machine, frames):
    dq = np.array([f.dq for f in frames])
    for j, axis in enumerate(machine.axes):
        assert np.max(np.abs(dq[:, j])) <= axis.limits_rad.vel * 1.001, axis.name


@pytest.mark.parametrize("profile_id", builtin_ids())
def test_every_builtin_through_the_drives(profile_id):
    profile = builtin(profile_id)
    machine = machine_of(profile)
    planned = plan(profile, machine)
    sim = simulate(planned)
    frames = sim.frames
    assert sim.final_state == "idle"
    assert [e.kind for e in sim.events] == ["started", "ended"]
    assert sim.events[-1].outcome == "completed"
    assert not any(f.alarms for f in frames)
    inside = [f for f in frames if f.phase == "profile"]
    t = series(inside, "t") - planned.profile_start
    g_cmd = series(inside, "g_cmd")
    assert np.max(np.abs(series(inside, "g") - g_cmd)) <= 0.1
    pw = planned.piecewise
    assert np.max(np.abs(series(inside, "gy") - np.interp(t, pw.t, pw.gy))) <= 0.1
    assert np.max(np.abs(series(inside, "gx") - np.interp(t, pw.t, pw.gx))) <= 0.1
    assert_rates_within_limits(machine, frames)
    assert abs(frames[-1].dq[0]) < 1e-6


ABORTS = sorted(RNG.uniform(0.2, ROR9_PLAN.profile_end, 200))


@pytest.fixture(scope="module")
def abort_runs():
    return [(t, simulate(ROR9_PLAN, abort_at=t)) for t in ABORTS]


def test_abort_at_random_instants_of_the_9g_run(abort_runs):
    bound = preflight(ROR9_PLAN).abort_to_rest_s
    for t_abort, sim in abort_runs:
        frames = sim.frames
        at = next(i for i, f in enumerate(frames) if f.t >= t_abort)
        g = series(frames, "g")
        # The abort takes effect at the tick after the command: measure from the commanded tick.
        assert g[at:].max() <= g[at] + 0.05, f"abort at {t_abort:.3f} s"
        assert np.max(np.abs(series(frames[at:], "gy"))) <= 0.15, f"abort at {t_abort:.3f} s"
        assert sim.events[-1].kind == "ended" and sim.events[-1].outcome == "aborted"
        assert sim.final_state == "idle"
        assert abs(frames[-1].dq[0]) < 1e-6
        assert frames[-1].t - frames[at].t <= bound
        assert not any(f.alarms for f in frames)
        assert_rates_within_limits(CFS, frames)


ESTOPS = sorted(RNG.uniform(0.2, ROR9_PLAN.profile_end, 30))


@pytest.mark.parametrize("t_estop", ESTOPS)
def test_estop_at_random_instants(t_estop):
    sim = simulate(ROR9_PLAN, estop_at=t_estop)
    frames = sim.frames
    at = next(i for i, f in enumerate(frames) if f.t >= t_estop)
    w0 = abs(frames[at].dq[0])
    decel = math.radians(CFS.axes[0].drive.quick_stop_decel_deg_s2)
    rest = next(i for i in range(at, len(frames)) if abs(frames[i].dq[0]) < 1e-6)
    assert frames[rest].t - frames[at].t <= w0 / decel + 1.0
    assert np.max(np.abs(series(frames[at:], "gy"))) <= 0.3
    assert sim.final_state == "estop"
    assert sim.events[-1].outcome == "estopped"
    assert not any(f.alarms for f in frames)


def test_gimbal_fault_gives_a_controlled_abort_and_waits_for_reset():
    sim = simulate(ROR9_PLAN, injections=(Injection(t=15.0, axis="roll", fault="axis_fault"),))
    kinds = [e.kind for e in sim.events]
    assert kinds[:3] == ["started", "faulted", "aborted"]
    assert sim.events[-1].outcome == "faulted"
    assert sim.final_state == "fault"
    g = series(sim.frames, "g")
    at = next(i for i, f in enumerate(sim.frames) if f.t >= 15.0)
    assert g[at:].max() <= g[at] + 0.05
    assert "abort" in {f.phase for f in sim.frames}


def test_frozen_pitch_encoder_is_found_as_following_error_and_aborts():
    sim = simulate(ROR9_PLAN, injections=(Injection(t=10.9, axis="pitch", fault="frozen_encoder"),))
    faults = {a for f in sim.frames for a in f.alarms}
    assert any("following error" in a and "pitch" in a for a in faults)
    assert sim.final_state == "fault" and sim.events[-1].outcome == "faulted"


def test_arm_fault_gives_the_estop_reaction():
    sim = simulate(ROR9_PLAN, injections=(Injection(t=15.0, axis="arm", fault="axis_fault"),))
    assert sim.final_state == "fault"
    assert "estop" in {f.phase for f in sim.frames}
    assert abs(sim.frames[-1].dq[0]) < 1e-6
    at = next(i for i, f in enumerate(sim.frames) if f.t >= 15.0)
    assert np.max(np.abs(series(sim.frames[at:], "gy"))) <= 0.3


def test_lost_setpoints_on_the_sdt_yaw_time_out_and_abort():
    planned = plan(builtin("sdt-2g-turn"), SDT)
    sim = simulate(planned, injections=(Injection(t=30.0, axis="yaw", fault="lost_setpoints"),))
    faults = {a for f in sim.frames for a in f.alarms}
    assert any("yaw" in a and "set-point" in a for a in faults), faults
    assert sim.final_state == "fault"


def run_until(runner, predicate, limit=100_000):
    for _ in range(limit):
        frame = runner.step()
        if predicate(frame):
            return frame
    raise AssertionError("condition not reached")


def test_state_machine_refusals_and_reset():
    runner = Runner(CFS, replan_inline=True)
    with pytest.raises(RunRefused, match="no hold to resume"):
        runner.resume()
    with pytest.raises(RunRefused, match="reset is for estop and fault"):
        runner.reset()
    assert runner.abort("nothing to abort", by="test") is False
    planned = plan(ROR9, CFS, start_q=runner.position())
    runner.start(planned, run_id=1)
    with pytest.raises(RunRefused, match="only start when idle"):
        runner.start(planned, run_id=2)
    runner.step()
    with pytest.raises(RunRefused, match="only start when idle"):
        runner.start(planned, run_id=2)
    runner.estop(by="test")
    run_until(runner, lambda f: f.state == "estop")
    with pytest.raises(RunRefused, match="only start when idle"):
        runner.start(planned, run_id=3)
    run_until(runner, lambda f: abs(f.dq[0]) < 1e-6)
    runner.reset(by="test")
    runner.step()
    assert runner.state == "idle"
    with pytest.raises(RunRefused, match="away from where the machine is"):
        runner.start(plan(ROR9, CFS, start_q=(1.0, 0.0, 0.0)), run_id=4)
    runner.start(plan(ROR9, CFS, start_q=runner.position()), run_id=5)
    runner.step()
    assert runner.state == "running"


def test_reset_refused_while_the_arm_turns():
    runner = Runner(CFS, replan_inline=True)
    runner.start(plan(ROR9, CFS, start_q=runner.position()))
    run_until(runner, lambda f: f.phase == "profile")
    runner.estop(by="test")
    runner.step()
    with pytest.raises(RunRefused, match="still turning"):
        runner.reset()


def test_hold_keeps_g_and_resume_finishes_the_profile():
    runner = Runner(CFS, replan_inline=True)
    events = []
    runner.on_event(events.append)
    runner.start(plan(ROR9, CFS, start_q=runner.position()))
    frame = run_until(runner, lambda f: f.phase == "profile" and f.g > 8.99)
    g_held = frame.g
    runner.hold(by="test")
    with pytest.raises(RunRefused, match="hold is possible"):
        runner.step()
        runner.hold(by="test")
    held = [run_until(runner, lambda f: True) for _ in range(800)]
    assert all(f.phase == "hold" for f in held)
    assert max(abs(f.g - g_held) for f in held) <= 0.05
    runner.resume(by="test")
    run_until(runner, lambda f: runner.state == "idle")
    assert [e.kind for e in events] == ["started", "held", "resumed", "ended"]
    assert events[-1].outcome == "completed"


def test_abort_during_a_hold():
    runner = Runner(CFS, replan_inline=True)
    events = []
    runner.on_event(events.append)
    runner.start(plan(ROR9, CFS, start_q=runner.position()))
    run_until(runner, lambda f: f.phase == "profile" and f.g > 5.0)
    runner.hold(by="test")
    run_until(runner, lambda f: f.phase == "hold")
    runner.abort("pilot not well", by="instructor")
    frames = []
    run_until(runner, lambda f: frames.append(f) or runner.state == "idle")
    assert "abort" in {f.phase for f in frames}
    assert events[-1].outcome == "aborted"
    assert any(e.kind == "aborted" and e.reason == "pilot not well" for e in events)


def test_a_slow_subscriber_loses_its_oldest_frames_and_is_told():
    runner = Runner(CFS, replan_inline=True)
    slow = runner.subscribe(maxlen=10)
    fast = runner.subscribe(maxlen=1000)
    for _ in range(25):
        runner.step()
    frames, dropped = slow.drain()
    assert dropped == 15 and [f.seq for f in frames] == list(range(15, 25))
    frames, dropped = fast.drain()
    assert dropped == 0 and len(frames) == 25
    assert slow.drain() == ([], 0)


def test_realtime_loop_ticks_every_period():
    runner = Runner(CFS)
    loop = RealtimeLoop(runner, time_scale=1.0)
    loop.start()
    time.sleep(1.0)
    loop.stop()
    timing = loop.timing()
    assert 180 <= timing.ticks <= 205  # 200 in one second, give or take the start and stop
    assert runner.latest is not None and runner.latest.seq == timing.ticks - 1
    runner.close()


def loop_policy(loop: RealtimeLoop) -> tuple[int, int]:
    """The loop thread's scheduling policy and priority, as the operating system has them."""
    policy = os.sched_getscheduler(loop.native_id)
    return policy, os.sched_getparam(loop.native_id).sched_priority


def test_a_loop_at_wall_clock_pace_runs_real_time_where_allowed_and_says_so():
    real, fast = RealtimeLoop(Runner(CFS)), RealtimeLoop(Runner(CFS), time_scale=4.0)
    for loop in (real, fast):
        loop.start()
    time.sleep(0.2)
    try:
        policy, priority = loop_policy(real)
        if policy == os.SCHED_FIFO:
            assert priority == RT_PRIORITY
            assert real.timing().scheduling == f"SCHED_FIFO {RT_PRIORITY}"
        else:
            assert real.timing().scheduling.startswith(f"normal (SCHED_FIFO {RT_PRIORITY} refused")
        # A simulation spins through most of its time: never at real-time priority.
        assert loop_policy(fast) == (os.SCHED_OTHER, 0)
        assert fast.timing().scheduling == "normal (faster than real time: a simulation)"
    finally:
        for loop in (real, fast):
            loop.stop()
            loop.runner.close()


class Cycle:
    """An object in a reference cycle: only the cyclic collector frees it."""

    def __init__(self) -> None:
        self.me = self


def test_while_a_loop_runs_it_owns_the_garbage_collector_and_still_frees_cycles(monkeypatch):
    monkeypatch.setattr(realtime, "FULL_COLLECTION_S", 0.2)  # not 30 s: a test cannot wait
    assert gc.isenabled()
    loop = RealtimeLoop(Runner(CFS))
    loop.start()
    time.sleep(0.1)
    try:
        # Automatic collection would run in this thread, holding the lock the loop needs.
        assert not gc.isenabled()
        freed = []
        for _ in range(3000):  # a few thresholds' worth of cycles made by another thread
            weakref.finalize(Cycle(), freed.append, 1)
        # The program goes on allocating objects that stay; a cycle still being built during a
        # collection went to an older generation and waits for that generation's turn.
        kept: list[list] = []
        end = time.monotonic() + 10.0
        while len(freed) < 3000:
            assert time.monotonic() < end, f"{len(freed)} of 3000 freed, counts {gc.get_count()}"
            kept.extend([] for _ in range(1000))
            time.sleep(0.005)
        assert loop.timing().ticks > 20
    finally:
        loop.stop()
        loop.runner.close()
    assert gc.isenabled()


def test_a_refused_real_time_priority_leaves_a_normal_loop_that_says_why(monkeypatch):
    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    loop = RealtimeLoop(Runner(CFS))
    loop.start()
    time.sleep(0.2)
    try:
        assert loop_policy(loop) == (os.SCHED_OTHER, 0)
        scheduling = loop.timing().scheduling
        assert scheduling.startswith("normal (SCHED_FIFO 10 refused: Operation not permitted;")
        assert loop.timing().ticks > 20  # it keeps time all the same
    finally:
        loop.stop()
        loop.runner.close()


PHASE_TRIGGERS = {
    "spinup": lambda f: f.phase == "spinup" and f.t > 3.0,
    "profile": lambda f: f.phase == "profile" and f.g > 5.0,
    "hold": lambda f: f.phase == "hold",
    "abort": lambda f: f.phase == "abort",
    "spindown": lambda f: f.phase == "spindown" and abs(f.dq[0]) < 2.0,
}
FAULTS = [
    ("roll", "axis_fault"),
    ("pitch", "frozen_encoder"),
    ("roll", "lost_setpoints"),
    ("arm", "axis_fault"),
]


@pytest.mark.parametrize("phase", list(PHASE_TRIGGERS))
@pytest.mark.parametrize(("axis", "fault"), FAULTS)
def test_a_drive_fault_in_every_phase_gets_its_documented_reaction(phase, axis, fault):
    """Gimbal faults: the run aborts under control (or keeps aborting / spinning down); an arm
    fault: the E-stop reaction. Either way the machine ends at rest in the fault state."""
    runner = Runner(CFS, replan_inline=True)
    events = []
    runner.on_event(events.append)
    runner.start(plan(ROR9, CFS, start_q=runner.position()))
    if phase == "hold":
        run_until(runner, PHASE_TRIGGERS["profile"])
        runner.hold(by="test")
    if phase == "abort":
        run_until(runner, PHASE_TRIGGERS["profile"])
        runner.abort("before the fault", by="test")
    run_until(runner, PHASE_TRIGGERS[phase])
    runner.inject_fault(axis, fault)
    frames = []
    run_until(
        runner,
        lambda f: (
            frames.append(f)
            or (runner.state == "fault" and abs(f.dq[0]) < 1e-6 and len(frames) > 5)
        ),
    )
    faulted = next(e for e in events if e.kind == "faulted")
    found = next(i for i, f in enumerate(frames) if f.t >= faulted.t)
    assert events[-1].kind == "ended" and events[-1].outcome == "faulted"
    reaction = {f.phase for f in frames[found:]}
    if axis == "arm":
        # The arm's drive brakes at its quick-stop deceleration, which adds tangential force:
        # this reaction's bars are the time to rest and the lateral force.
        assert "estop" in reaction
        assert max(abs(f.gy) for f in frames) <= 0.3
    else:
        # A frozen encoder or lost set-points are found only after the drive's window and
        # time-out; from then on G does not rise.
        assert max(f.g for f in frames[found:]) <= frames[found].g + 0.05
        if phase in ("spinup", "profile", "hold"):
            assert "abort" in reaction
    with pytest.raises(RunRefused):
        runner.start(plan(ROR9, CFS, start_q=runner.position()))
    braking = DriveState.FAULT_REACTION_ACTIVE
    run_until(runner, lambda f: braking not in runner.drives.status().states)
    runner.reset(by="test")
    runner.step()
    assert runner.state == "idle"
