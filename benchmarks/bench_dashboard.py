"""The dashboard's weight and its steadiness over a long run, in headless Chromium.

- Page weight: bytes of the dashboard's HTML, JS and CSS (the files in static/, and what the
  browser actually fetched for one load), raw and gzip-compressed.
- With the page streaming a run from `centrifuge serve` in real time (200 frames/s): the page's
  frame rate (requestAnimationFrame callbacks per second, counted by a script of the benchmark's
  own, not the page's) and its JS heap, DOM nodes and event listeners over time (CDP
  `Performance.getMetrics`; the heap also after a forced collection at the start and the end),
  plus what the page says about the telemetry (frames/s, lost, lag) and the server's loop.

The run is a 3 G hold started from the page's Start button, so the page's heartbeats keep it
going. Nothing is asserted.

Run: python benchmarks/bench_dashboard.py [--minutes 10] [--sample-s 10] [--view]
(--view shows the 3D view beside the charts; it shares the page's main thread).
"""

from __future__ import annotations

import argparse
import contextlib
import gzip
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
from bench_telemetry import TOKEN, cpu_seconds, start_server
from playwright.sync_api import sync_playwright

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # the tests' browser set-up, so both launch the same Chromium
from tests.browser import CHROMIUM, CHROMIUM_ARGS  # noqa: E402

STATIC = REPO / "static"
RAF_COUNTER = """
window.__benchFrames = 0;
(function tick() { window.__benchFrames++; requestAnimationFrame(tick); })();
"""
MB = 1024 * 1024


def page_weight() -> None:
    kinds: dict[str, list[int]] = {}
    for path in sorted(STATIC.iterdir()):
        if path.suffix in (".html", ".js", ".css"):
            data = path.read_bytes()
            sizes = kinds.setdefault(path.suffix, [0, 0, 0])
            sizes[0] += 1
            sizes[1] += len(data)
            sizes[2] += len(gzip.compress(data, 9))
    print("page weight (static/):")
    for suffix, (files, raw, packed) in kinds.items():
        print(f"  {suffix:5s} {files:2d} file(s) {raw:7d} bytes, gzip {packed:6d}")
    raw = sum(k[1] for k in kinds.values())
    packed = sum(k[2] for k in kinds.values())
    print(f"  total    {raw:7d} bytes, gzip {packed:6d}")


def descendants_cpu() -> float:
    """CPU seconds so far of every process below this one (Playwright's driver and the
    Chromium it launched), from /proc."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            parents[int(entry.name)] = int(fields[1])
    mine, total = {os.getpid()}, 0.0
    for pid in sorted(parents):  # children have higher pids than their parents, mostly
        chain, p = [], pid
        while p in parents and p not in mine and p > 1:
            chain.append(p)
            p = parents[p]
        if p in mine:
            mine.update(chain)
    for pid in mine - {os.getpid()}:
        with contextlib.suppress(OSError):  # ended meanwhile
            total += cpu_seconds(pid)
    return total


def metrics(cdp) -> dict[str, float]:
    return {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}


def collected_heap(cdp) -> float:
    cdp.send("HeapProfiler.collectGarbage")
    return metrics(cdp)["JSHeapUsedSize"]


def run(minutes: float, sample_s: float, view: bool) -> None:
    with tempfile.TemporaryDirectory() as folder:
        proc, port = start_server(Path(folder))
        base = f"http://127.0.0.1:{port}"
        api = httpx.Client(base_url=base, headers={"Authorization": f"Bearer {TOKEN}"})
        hold_s = minutes * 60 + 120
        profile = {
            "name": f"Bench hold {hold_s:.0f} s at 3 G",
            "baseline_g": 1.4,
            "segments": [
                {"type": "ramp", "to_g": 3.0, "rate_g_s": 1.0},
                {"type": "hold", "duration_s": hold_s},
            ],
        }
        profile_id = api.post("/api/profiles", json=profile).raise_for_status().json()["id"]
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
                context = browser.new_context(viewport={"width": 1920, "height": 1080})
                show = "yes" if view else "no"
                context.add_init_script(
                    f"try {{ localStorage.setItem('centrifuge.show-view', '{show}'); }} catch {{}}"
                )
                context.add_init_script(RAF_COUNTER)
                page = context.new_page()
                page.set_default_timeout(60_000)
                fetched: list[int] = []
                page.on(
                    "response",
                    lambda r: (
                        fetched.append(len(r.body()))
                        if r.url.startswith(f"{base}/static/") or r.url == f"{base}/"
                        else None
                    ),
                )
                page.goto(f"{base}/?token={TOKEN}")
                page.wait_for_selector("#link:text-is('live')")
                print(f"fetched for one load: {len(fetched)} responses, {sum(fetched)} bytes")
                page.click(f"#profile-list li[data-profile='{profile_id}'] button")
                page.wait_for_selector("#plan-verdict[data-feasible='true']")
                page.fill("#trainee", "benchmark")
                page.click("#start")
                page.wait_for_function("document.querySelector('#state').textContent === 'running'")
                cdp = context.new_cdp_session(page)
                cdp.send("Performance.enable")
                time.sleep(min(5.0, sample_s))  # past the spin-up's first seconds
                heap_start = collected_heap(cdp)
                samples = sample(page, cdp, api, proc.pid, minutes * 60, sample_s)
                heap_end = collected_heap(cdp)
                state = api.get("/api/run").json()
                page.click("#abort")
                browser.close()
        finally:
            api.post("/api/run/abort", json={"reason": "benchmark over"})
            proc.terminate()
            proc.wait(30)
    summarize(samples, heap_start, heap_end, state, view)


def sample(page, cdp, api, pid: int, seconds: float, every: float) -> list[dict]:
    print(
        f"{'t s':>6} {'fps':>5} {'heap MB':>8} {'nodes':>6} {'listen':>6} {'main %':>6} "
        f"{'frames/s':>9} {'lost':>6} {'lag':>7} {'loop p99 ms':>11} {'CPU srv':>7} "
        f"{'browser':>7}"
    )
    rows = []
    start = time.monotonic()
    frames0 = page.evaluate("window.__benchFrames")
    cpu0, browser0, last = cpu_seconds(pid), descendants_cpu(), start
    busy0 = metrics(cdp)["TaskDuration"]
    while time.monotonic() - start < seconds:
        time.sleep(every)
        now = time.monotonic()
        frames = page.evaluate("window.__benchFrames")
        cpu, browser = cpu_seconds(pid), descendants_cpu()
        m = metrics(cdp)
        loop = api.get("/api/health").json()["loop"]
        row = {
            "t": now - start,
            "fps": (frames - frames0) / (now - last),
            "heap": m["JSHeapUsedSize"],
            "nodes": m["Nodes"],
            "listeners": m["JSEventListeners"],
            "rate": page.inner_text("#telemetry-rate"),
            "lost": page.inner_text("#telemetry-dropped"),
            "lag": page.inner_text("#telemetry-lag"),
            "p99": loop["lateness_p99_ms"],
            "cpu": (cpu - cpu0) / (now - last),
            "browser": (browser - browser0) / (now - last),
            "main": (m["TaskDuration"] - busy0) / (now - last),
        }
        frames0, cpu0, browser0, busy0, last = frames, cpu, browser, m["TaskDuration"], now
        rows.append(row)
        print(
            f"{row['t']:6.0f} {row['fps']:5.1f} {row['heap'] / MB:8.2f} {row['nodes']:6.0f} "
            f"{row['listeners']:6.0f} {row['main'] * 100:6.1f} {row['rate']:>9} {row['lost']:>6} "
            f"{row['lag']:>7} {row['p99']:11.3f} {row['cpu']:7.2f} {row['browser']:7.2f}",
            flush=True,
        )
    return rows


def summarize(rows: list[dict], heap_start: float, heap_end: float, state: dict, view: bool):
    fps = np.array([r["fps"] for r in rows])
    t = np.array([r["t"] for r in rows]) / 60.0
    heap = np.array([r["heap"] for r in rows]) / MB
    slope = np.polyfit(t, heap, 1)[0] if len(rows) > 1 else float("nan")
    print(
        f"\n{t[-1]:.1f} min streaming a run (3D view {'shown' if view else 'hidden'}); "
        f"still {state['state']} / {state['phase']} at the end\n"
        f"frame rate: mean {fps.mean():.1f}, min {fps.min():.1f}, max {fps.max():.1f} fps\n"
        f"page main thread busy {np.mean([r['main'] for r in rows]):.0%}; CPU (cores busy) "
        f"browser {np.mean([r['browser'] for r in rows]):.2f}, server "
        f"{np.mean([r['cpu'] for r in rows]):.2f}; server loop lateness p99 (last sample) "
        f"{rows[-1]['p99']:.2f} ms\n"
        f"JS heap used: {heap.min():.2f}-{heap.max():.2f} MB over the samples, trend "
        f"{slope * 1024:+.1f} kB/min; after a forced collection {heap_start / MB:.2f} MB at the "
        f"start, {heap_end / MB:.2f} MB at the end ({(heap_end - heap_start) / 1024:+.0f} kB)\n"
        f"DOM nodes {rows[0]['nodes']:.0f} -> {rows[-1]['nodes']:.0f}, event listeners "
        f"{rows[0]['listeners']:.0f} -> {rows[-1]['listeners']:.0f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="how long to stream a run")
    parser.add_argument("--sample-s", type=float, default=10.0, help="seconds between samples")
    parser.add_argument("--view", action="store_true", help="show the 3D view beside the charts")
    args = parser.parse_args()
    print(
        f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"{sys.platform}"
    )
    page_weight()
    run(args.minutes, args.sample_s, args.view)


if __name__ == "__main__":
    main()
