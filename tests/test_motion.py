"""The motion process: the runner and its loop in a process of their own, seen from the console
(`MotionProcess`) and, where the console itself misbehaves, from a stand-in speaking its wire."""

from __future__ import annotations

import itertools
import os
import signal
import socket
import subprocess
import sys
import time
from multiprocessing.connection import Connection

import pytest

from app.motion import MotionProcess, MotionUnavailable
from app.motion._wire import CONSOLE_SILENCE_S, Call, LogRecord, Reply, Setup
from app.runner import RunEvent, RunRefused
from app.telemetry import Frame
from core.library import builtin
from core.machine import load_machine
from core.planner import plan
from tests.service_harness import REPO, wait_for

CFS = load_machine("cfs")
ROR9_PLAN = plan(builtin("ror-9g"), CFS)
SCALE = 20.0


@pytest.fixture
def motion():
    process = MotionProcess(CFS, time_scale=SCALE)
    process.start()
    yield process
    process.stop()


def test_a_run_in_the_motion_process_reaches_the_console_frame_by_frame(motion):
    runner = motion.runner
    queue = runner.subscribe(100_000)
    events: list[RunEvent] = []
    runner.on_event(events.append)
    assert motion.running and motion.pid not in (None, os.getpid())
    assert os.path.exists(f"/proc/{motion.pid}")  # a process of its own

    runner.start(ROR9_PLAN, run_id=7, trainee="t", by="instructor")
    wait_for(lambda: [e.kind for e in events][-1:] == ["ended"], 20.0, "the run to end")
    time.sleep(0.1)
    frames, dropped = queue.drain()

    assert dropped == 0
    seqs = [f.seq for f in frames]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # nothing lost or reordered
    assert all(isinstance(f, Frame) for f in frames)
    assert [e.kind for e in events] == ["started", "ended"]
    assert events[0].run_id == 7 and events[-1].outcome == "completed"
    running = [f for f in frames if f.state == "running"]
    assert abs(max(f.g for f in running) - 9.0) < 0.1
    # Made at the motion process's pace: 200 frames a simulated second, `SCALE` times faster.
    walls = [f.wall for f in running]
    assert all(b >= a for a, b in itertools.pairwise(walls))
    rate = (len(walls) - 1) / (walls[-1] - walls[0])
    assert 0.8 * 200 * SCALE < rate < 1.2 * 200 * SCALE
    assert runner.state == "idle" and runner.latest is not None
    assert runner.latest.seq >= frames[-1].seq
    assert motion.timing().ticks > len(frames)


def test_refusals_come_back_with_the_runners_reason_and_change_nothing(motion):
    runner = motion.runner
    with pytest.raises(
        RunRefused, match=r"^hold is possible during spin-up or the profile; now idle$"
    ):
        runner.hold(by="instructor")
    with pytest.raises(RunRefused, match="reset is for estop and fault; the machine is idle"):
        runner.reset(by="instructor")
    moved = plan(builtin("ror-9g"), CFS, start_q=(1.0, 0.0, 0.0))
    with pytest.raises(RunRefused, match="plan it from the machine's present position"):
        runner.start(moved, run_id=1)
    assert runner.state == "idle" and runner.run_info is None
    assert runner.abort("nothing to abort", by="instructor") is False


def test_an_alarm_set_before_the_process_starts_is_in_its_first_frames():
    motion = MotionProcess(CFS, time_scale=SCALE)
    motion.runner.set_alarm("storage", "the run database is read-only")
    motion.start()
    try:
        wait_for(lambda: motion.runner.latest is not None, what="a frame")
        assert motion.runner.latest.alarms == ("the run database is read-only",)
        motion.runner.set_alarm("storage", None)
        time.sleep(0.05)
        assert motion.runner.latest.alarms == ()
    finally:
        motion.stop()


def test_a_motion_process_that_dies_leaves_a_console_that_says_so(motion):
    os.kill(motion.pid, signal.SIGKILL)
    wait_for(lambda: not motion.running, what="the console to notice")
    runner = motion.runner
    assert runner.state == "fault"  # nothing can be commanded
    with pytest.raises(MotionUnavailable, match="the motion process ended"):
        runner.abort("too late", by="instructor")
    with pytest.raises(MotionUnavailable):
        runner.start(ROR9_PLAN, run_id=1)
    assert motion.timing().scheduling.startswith("not running: the motion process ended")


def test_a_motion_process_that_does_not_answer_is_not_taken_for_gone(motion):
    os.kill(motion.pid, signal.SIGSTOP)  # there, but not answering (a stuck machine)
    try:
        with pytest.raises(MotionUnavailable, match="did not answer state within 2 s"):
            motion.runner.state  # noqa: B018 (the property makes the call)
        assert not motion.runner.gone and motion.running
    finally:
        os.kill(motion.pid, signal.SIGCONT)
    wait_for(lambda: motion.runner.state == "idle", what="answers again")  # late replies skipped
    assert motion.runner.run_info is None


def test_stop_ends_the_process_and_its_threads():
    motion = MotionProcess(CFS, time_scale=SCALE)
    motion.start()
    pid = motion.pid
    motion.stop()
    assert not motion.running and motion.pid is None
    assert not os.path.exists(f"/proc/{pid}")  # ended and reaped
    with pytest.raises(MotionUnavailable, match="not running"):
        motion.runner.hold(by="instructor")


class StandIn:
    """The console's side of the wire, written out: a console that can misbehave on purpose."""

    def __init__(self, program: tuple[str, ...] = (sys.executable, "-m", "app.motion")) -> None:
        control, theirs_control = socket.socketpair()
        stream, theirs_stream = socket.socketpair()
        fds = (theirs_control.fileno(), theirs_stream.fileno())
        self.proc = subprocess.Popen([*program, *map(str, fds)], pass_fds=fds, cwd=REPO)
        theirs_control.close()
        theirs_stream.close()
        self.control = Connection(control.detach())
        self.stream = Connection(stream.detach(), writable=False)
        self.control.send(Setup(CFS, SCALE, {}))
        assert self.control.poll(30.0) and self.control.recv() == Reply(0, "ok", "ready")
        self.items: list[object] = []

    def call(self, name, *args, **kwargs) -> Reply:
        self.control.send(Call(1, name, args, kwargs))
        assert self.control.poll(5.0)
        return self.control.recv()

    def read_until(self, predicate, timeout: float) -> None:
        end = time.monotonic() + timeout
        while not any(predicate(item) for item in self.items):
            assert time.monotonic() < end, "timed out"
            if self.stream.poll(0.1):
                self.items.extend(self.stream.recv())

    def read_to_end(self, timeout: float) -> None:
        end = time.monotonic() + timeout
        try:
            while time.monotonic() < end:
                if self.stream.poll(0.1):
                    self.items.extend(self.stream.recv())
        except EOFError:
            return
        raise AssertionError("the motion process did not end")

    def frames(self) -> list[Frame]:
        return [i for i in self.items if isinstance(i, Frame)]

    def events(self) -> list[RunEvent]:
        return [i for i in self.items if isinstance(i, RunEvent)]


def _at_full_g(item) -> bool:
    return isinstance(item, Frame) and item.g > 8.9


def test_when_the_consoles_process_ends_the_run_is_aborted_and_the_arm_brought_to_rest():
    console = StandIn()
    assert console.call("start", ROR9_PLAN, run_id=3).outcome == "ok"
    console.read_until(_at_full_g, 20.0)
    console.control.close()  # what the kernel does for a console killed with kill -9
    console.read_to_end(30.0)
    assert console.proc.wait(5.0) == 0

    kinds = [(e.kind, e.reason) for e in console.events()]
    assert kinds[:2] == [("started", ""), ("aborted", "the console's process ended")]
    assert console.events()[-1].outcome == "aborted"
    after = [f for f in console.frames() if f.t >= console.events()[1].t]
    assert max(f.g for f in after) < 9.05  # the abort brakes, never raises G
    assert abs(after[-1].dq[0]) < 1e-6  # at rest when the process ended


def test_a_console_that_stops_calling_gets_its_run_aborted():
    console = StandIn()
    try:
        assert console.call("start", ROR9_PLAN, run_id=4).outcome == "ok"
        console.read_until(_at_full_g, 20.0)
        assert console.call("hold", by="instructor").outcome == "ok"  # at 9 G until resumed
        silent_from = time.time()
        console.read_until(lambda i: isinstance(i, RunEvent) and i.kind == "aborted", 10.0)
        aborted = next(e for e in console.events() if e.kind == "aborted")
        assert aborted.reason == f"the console did not call for {CONSOLE_SILENCE_S:g} s"
        assert CONSOLE_SILENCE_S - 0.5 <= aborted.wall - silent_from <= CONSOLE_SILENCE_S + 1.0
    finally:
        console.call("stop")
        console.proc.wait(5.0)


def test_sigterm_and_ctrl_c_do_not_drop_the_arm_the_console_decides():
    console = StandIn()
    try:
        assert console.call("start", ROR9_PLAN, run_id=5).outcome == "ok"
        console.read_until(_at_full_g, 20.0)
        console.proc.send_signal(signal.SIGTERM)
        console.proc.send_signal(signal.SIGINT)
        time.sleep(0.3)
        assert console.proc.poll() is None
        assert console.call("state") == Reply(1, "ok", "running")
        assert console.call("no_such_call").outcome == "error"
    finally:
        console.call("stop")
        assert console.proc.wait(5.0) == 0


def test_a_motion_process_that_cannot_start_is_reported_with_its_own_words(monkeypatch):
    monkeypatch.setattr(sys, "executable", "/bin/sh")  # `sh -m app.motion ...`: not Python
    motion = MotionProcess(CFS, time_scale=SCALE)
    with pytest.raises(MotionUnavailable, match=r"^the motion process did not start: .*\S"):
        motion.start()
    assert not motion.running and motion.pid is None


# The motion process with a loop that fails after 100 ticks (a bug in the loop itself, which the
# runner's fail-safe tick cannot catch).
FAILING_LOOP = """
import sys
from app import realtime
from app.motion._host import main
tick = realtime.RealtimeLoop._tick_until_stopped
def failing(self, collector):
    step = self.runner.step
    def counted():
        if self.runner.latest is not None and self.runner.latest.seq >= 100:
            raise RuntimeError("a bug in the loop")
        return step()
    self.runner.step = counted
    tick(self, collector)
realtime.RealtimeLoop._tick_until_stopped = failing
raise SystemExit(main(sys.argv[1:]))
"""


def test_a_motion_process_whose_loop_dies_ends_and_says_why():
    console = StandIn(program=(sys.executable, "-c", FAILING_LOOP))
    console.read_to_end(10.0)
    assert console.proc.wait(5.0) == 1
    logged = [i.message for i in console.items if isinstance(i, LogRecord)]
    assert "the real-time loop has stopped: the motion process ends" in logged
    assert console.frames()[-1].seq == 100  # the last frame before the failing tick
