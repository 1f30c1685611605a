"""The real-time loop for 60 s of wall time (default) flying ROR 9 G: lateness, overruns, compute.

Run: python benchmarks/bench_loop.py [seconds]   (prints figures; nothing is asserted)
"""

from __future__ import annotations

import os
import platform
import sys
import time

from app.realtime import RealtimeLoop
from app.runner import Runner
from core.library import builtin
from core.machine import load_machine
from core.planner import plan


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0
    print(f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    machine = load_machine("cfs")
    runner = Runner(machine)
    loop = RealtimeLoop(runner, time_scale=1.0)
    profile = builtin("ror-9g")
    loop.start()
    end = time.monotonic() + seconds
    runs = 0
    while time.monotonic() < end:
        if runner.state == "idle":
            runner.start(plan(profile, machine, start_q=runner.position()), run_id=runs)
            runs += 1
        time.sleep(0.05)
    loop.stop()
    runner.close()
    t = loop.timing()
    print(
        f"{seconds:.0f} s real time, {t.ticks} ticks, {runs} run(s) of {profile.name} started\n"
        f"tick lateness p50 {t.lateness_p50_ms:.3f} ms, p99 {t.lateness_p99_ms:.3f} ms, "
        f"max {t.lateness_max_ms:.3f} ms; overruns {t.overruns}\n"
        f"compute per tick p50 {t.compute_p50_ms:.3f} ms, p99 {t.compute_p99_ms:.3f} ms, "
        f"max {t.compute_max_ms:.3f} ms"
    )


if __name__ == "__main__":
    main()
