"""The console under load for a whole run: 50 telemetry clients of which a few never read (stalled),
clients polling GET /api/run, and a 3D-view client, during back-to-back runs for 5 minutes.

Prints the real-time loop's lateness and overruns (the loop's own statistics over the last minute,
sampled every 10 s), whether the normal clients saw any gap in the frame sequence, and the resident
memory of the server and its motion process every 10 s (it should stay flat), and the CPU time a
hypervisor took from the machine meanwhile (on a virtual machine, the loop's stalls come with it).
Nothing is asserted.

Run: python benchmarks/bench_load.py [seconds] [clients] [stalled] [pollers]
"""

from __future__ import annotations

import asyncio
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
from bench_telemetry import (
    OBSERVER,
    TOKEN,
    cpu_seconds,
    motion_pid,
    start_server,
    telemetry_client,
    view_client,
)
from websockets.asyncio.client import connect


def steal_ms() -> float:
    """CPU time the hypervisor has taken from this (virtual) machine since boot, all CPUs, ms."""
    fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
    return int(fields[8]) * 1e3 / os.sysconf("SC_CLK_TCK")


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


async def stalled_client(port: int, until: float) -> None:
    """Connects, reads the hello, then never reads again: its queue fills and drops."""
    async with connect(f"ws://127.0.0.1:{port}/ws/telemetry?token={OBSERVER}", max_queue=1) as ws:
        await ws.recv()
        await asyncio.sleep(max(0.0, until - time.monotonic()))


async def poller(api: httpx.AsyncClient, until: float, counts: list[int]) -> None:
    while time.monotonic() < until:
        (await api.get("/api/run")).raise_for_status()
        counts[0] += 1
        await asyncio.sleep(0.1)


async def keep_flying(api: httpx.AsyncClient, until: float, runs: list[int]) -> None:
    """Start ROR 9 G whenever the machine is idle."""
    while time.monotonic() < until - 45:
        state = (await api.get("/api/run")).json()["state"]
        if state == "idle":
            reply = await api.post("/api/run", json={"profile_id": "ror-9g", "trainee": "load"})
            if reply.status_code == 202:
                runs[0] += 1
        await asyncio.sleep(1.0)


async def sampler(api: httpx.AsyncClient, pid: int, until: float, rows: list[tuple]) -> None:
    start = time.monotonic()
    motion = motion_pid(pid)
    while time.monotonic() < until:
        loop = (await api.get("/api/health")).json()["loop"]
        rows.append((time.monotonic() - start, loop, rss_mb(pid), rss_mb(motion)))
        await asyncio.sleep(10.0)


async def load(port: int, pid: int, seconds: float, clients: int, stalled: int, pollers: int):
    until = time.monotonic() + seconds
    normal = clients - stalled
    delays: list[list[float]] = [[] for _ in range(normal)]
    gaps: list[int] = []
    rows: list[tuple] = []
    polls, runs = [0], [0]
    headers = {"Authorization": f"Bearer {TOKEN}"}
    async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", headers=headers) as api:
        motion = motion_pid(pid)
        cpu_before, motion_before, wall = cpu_seconds(pid), cpu_seconds(motion), time.monotonic()
        steal_before = steal_ms()
        tasks = [
            *(telemetry_client(port, until, delays[i], gaps) for i in range(normal)),
            *(stalled_client(port, until) for _ in range(stalled)),
            *(poller(api, until, polls) for _ in range(pollers)),
            view_client(port, until),
            keep_flying(api, until, runs),
            sampler(api, pid, until, rows),
        ]
        await asyncio.gather(*tasks)
        wall = time.monotonic() - wall
        server_cpu = (cpu_seconds(pid) - cpu_before) / wall
        motion_cpu = (cpu_seconds(motion) - motion_before) / wall
        stolen = steal_ms() - steal_before
        final = (await api.get("/api/health")).json()["loop"]
        await api.post("/api/run/abort", json={"reason": "benchmark over"})
    print(
        f"{normal} reading + {stalled} stalled telemetry clients, {pollers} pollers (10 Hz), "
        f"a 3D-view client, {runs[0]} runs of ROR 9 G, {seconds:.0f} s"
    )
    print("  t [s]   lateness p50/p99/max [ms]   overruns   RSS [MB] server  motion")
    for t, loop, rss, motion_rss in rows:
        print(
            f"  {t:5.0f}   {loop['lateness_p50_ms']:.3f} / {loop['lateness_p99_ms']:.3f} / "
            f"{loop['lateness_max_ms']:.3f}   {loop['overruns']:8d}   "
            f"{rss:14.1f}  {motion_rss:6.1f}"
        )
    all_delays = np.concatenate([np.asarray(d) for d in delays] + [np.zeros(0)]) * 1e3
    print(
        f"final minute: lateness p99 {final['lateness_p99_ms']:.3f} ms, max "
        f"{final['lateness_max_ms']:.3f} ms, overruns since start {final['overruns']}, compute "
        f"p99 {final['compute_p99_ms']:.3f} ms"
    )
    print(
        f"reading clients: {len(all_delays)} frames, gaps {sum(gaps)} frames; delay p50 "
        f"{np.percentile(all_delays, 50):.1f} ms, p99 {np.percentile(all_delays, 99):.1f} ms; "
        f"polls {polls[0]}; CPU server {server_cpu:.2f}, motion process {motion_cpu:.2f} of "
        f"{os.cpu_count()} cores"
    )
    # A loop whose virtual CPU the hypervisor takes away cannot tick, whatever its priority.
    print(f"hypervisor steal during the run: {stolen:.0f} ms of CPU time (/proc/stat)")


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 300.0
    clients = int(sys.argv[2]) if len(sys.argv) > 2 else 50
    stalled = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    pollers = int(sys.argv[4]) if len(sys.argv) > 4 else 5
    print(f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as folder:
        proc, port = start_server(Path(folder))
        try:
            asyncio.run(load(port, proc.pid, seconds, clients, stalled, pollers))
        finally:
            proc.terminate()
            proc.wait(30)


if __name__ == "__main__":
    main()
