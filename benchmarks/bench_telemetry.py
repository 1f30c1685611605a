"""Telemetry under load: `centrifuge serve` (real time, 3D view on) with 20 WebSocket clients and
one 3D-view client during a ROR 9 G run.

Prints the real-time loop's tick lateness (from /api/health, the loop's own statistics over the
last minute) and the frame delay at the clients: receive time minus the frame's `wall` (the Unix
time the loop made it), so it includes the wait for the next 20 ms batch. Nothing is asserted.

Run: python benchmarks/bench_telemetry.py [seconds] [clients]
"""

from __future__ import annotations

import asyncio
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
import viser
from websockets.asyncio.client import connect

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # the tests' way of finding a console's motion process
from tests.service_harness import motion_pid  # noqa: E402

TOKEN = "bench-instructor-token-0123456789"
OBSERVER = "bench-observer-token-0123456789"


def start_server(folder: Path) -> tuple[subprocess.Popen, int]:
    env = {
        **os.environ,
        "CENTRIFUGE_INSTRUCTOR_TOKEN": TOKEN,
        "CENTRIFUGE_OBSERVER_TOKEN": OBSERVER,
        "PYTHONUNBUFFERED": "1",
    }
    log = folder / "serve.log"
    with log.open("w") as out:  # a file, not a pipe: nobody has to keep reading it
        proc = subprocess.Popen(
            [sys.executable, "-m", "app", "serve", "--port", "0", "--db", str(folder / "b.db")],
            cwd=REPO,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    end = time.monotonic() + 30
    while time.monotonic() < end:
        found = re.search(r"at http://127\.0\.0\.1:(\d+)/", log.read_text())
        if found:
            try:
                url = f"http://127.0.0.1:{found.group(1)}/api/health"
                if httpx.get(url).status_code == 200:
                    return proc, int(found.group(1))
            except httpx.HTTPError:
                pass
        time.sleep(0.1)
    proc.kill()
    raise RuntimeError(f"serve did not start:\n{log.read_text()}")


async def telemetry_client(port: int, until: float, delays: list[float], gaps: list[int]) -> int:
    """Read frames until `until` (monotonic); record each frame's delay; count messages."""
    messages = 0
    last_seq = None
    async with connect(f"ws://127.0.0.1:{port}/ws/telemetry?token={TOKEN}") as ws:
        await ws.recv()  # hello
        while time.monotonic() < until:
            data = await ws.recv()
            now = time.time()
            message = json.loads(data)
            messages += 1
            for frame in message["frames"]:
                delays.append(now - frame["wall"])
                if last_seq is not None and frame["seq"] != last_seq + 1:
                    gaps.append(frame["seq"] - last_seq - 1)
                last_seq = frame["seq"]
    return messages


async def view_client(port: int, until: float) -> int:
    """A 3D view in a browser: the viser WebSocket through the console's /view proxy."""
    received = 0
    async with connect(
        f"ws://127.0.0.1:{port}/view?token={TOKEN}",
        subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
        max_size=None,
    ) as ws:
        while time.monotonic() < until:
            try:
                await asyncio.wait_for(ws.recv(), timeout=max(0.01, until - time.monotonic()))
            except TimeoutError:
                break
            received += 1
    return received


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (Linux /proc), s."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


async def load(port: int, pid: int, seconds: float, clients: int) -> None:
    until = time.monotonic() + seconds
    delays: list[list[float]] = [[] for _ in range(clients)]
    gaps: list[int] = []
    async with httpx.AsyncClient(
        base_url=f"http://127.0.0.1:{port}", headers={"Authorization": f"Bearer {TOKEN}"}
    ) as api:
        tasks = [
            asyncio.create_task(telemetry_client(port, until, delays[i], gaps))
            for i in range(clients)
        ]
        view = asyncio.create_task(view_client(port, until))
        await asyncio.sleep(1.0)
        before = (await api.get("/api/health")).json()["loop"]
        motion = motion_pid(pid)
        cpu_before, mine_before, wall = cpu_seconds(pid), time.process_time(), time.monotonic()
        motion_before = cpu_seconds(motion)
        reply = await api.post("/api/run", json={"profile_id": "ror-9g", "trainee": "bench"})
        reply.raise_for_status()
        messages = await asyncio.gather(*tasks)
        view_messages = await view
        wall = time.monotonic() - wall
        server_cpu = (cpu_seconds(pid) - cpu_before) / wall
        motion_cpu = (cpu_seconds(motion) - motion_before) / wall
        client_cpu = (time.process_time() - mine_before) / wall
        health = (await api.get("/api/health")).json()
        await api.post("/api/run/abort", json={"reason": "benchmark over"})
    loop = health["loop"]
    all_delays = np.concatenate([np.asarray(d) for d in delays] + [np.zeros(0)]) * 1e3
    print(
        f"{clients} telemetry clients + 1 3D-view client for {seconds:.0f} s "
        f"(ROR 9 G started after 1 s)\n"
        f"loop: {loop['ticks']} ticks, lateness p50 {loop['lateness_p50_ms']:.3f} ms, "
        f"p99 {loop['lateness_p99_ms']:.3f} ms, max {loop['lateness_max_ms']:.3f} ms; "
        f"overruns {loop['overruns']} ({loop['overruns'] - before['overruns']} during the run); "
        f"compute p99 {loop['compute_p99_ms']:.3f} ms"
    )
    if len(all_delays):
        print(
            f"frame delay at the clients (receive - made): p50 "
            f"{np.percentile(all_delays, 50):.1f} ms, p99 {np.percentile(all_delays, 99):.1f} ms,"
            f" max {all_delays.max():.1f} ms over {len(all_delays)} frames\n"
            f"messages per client per second: {np.mean(messages) / seconds:.1f}; "
            f"frames lost by the clients: {sum(gaps)}"
        )
    print(
        f"3D-view messages received: {view_messages}; CPU (cores busy) server {server_cpu:.2f}, "
        f"its motion process {motion_cpu:.2f}, these clients {client_cpu:.2f}, of {os.cpu_count()}"
    )


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 30.0
    clients = int(sys.argv[2]) if len(sys.argv) > 2 else 20
    print(f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as folder:
        proc, port = start_server(Path(folder))
        try:
            asyncio.run(load(port, proc.pid, seconds, clients))
        finally:
            proc.terminate()
            proc.wait(30)


if __name__ == "__main__":
    main()
