"""A console killed mid-run (SIGKILL) and started again on the same database; a console stopped
mid-run (SIGTERM)."""

from __future__ import annotations

import csv
import io
import os
import signal
import time
from datetime import datetime

from app.store import Store
from tests.service_harness import (
    ServerProcess,
    assert_row_is_frame,
    motion_pid,
    run_frames,
    wait_for,
)

FLUSH_S = 0.5
"""The recorder stores what is queued this often (app.store)."""


def test_a_killed_server_restarted_marks_the_run_interrupted_with_its_telemetry(tmp_path):
    db = tmp_path / "console.db"
    first = ServerProcess(db, time_scale=1.0)
    telemetry = first.telemetry()
    with first.client() as api:
        reply = api.post("/api/run", json={"profile_id": "ror-9g", "trainee": "Lt. Crash"})
        assert reply.status_code == 202, reply.text
    run_id = reply.json()["run"]["run_id"]
    wait_for(lambda: any(f["t"] >= 2.5 for f in telemetry.frames()), 20.0, "2.5 s of run")
    orphan = motion_pid(first.proc.pid)
    first.kill()
    killed_at = time.time()
    wait_for(lambda: telemetry.closed is not None, 10.0, "the socket to drop")
    received = run_frames(telemetry.frames())
    assert received[-1]["t"] >= 2.5

    second = ServerProcess(db)
    try:
        assert f"runs [{run_id}] were left open by a previous server" in second.output
        with second.client() as api:
            record = api.get(f"/api/runs/{run_id}").json()["run"]
            assert record["outcome"] == "interrupted"
            rows = list(csv.reader(io.StringIO(api.get(f"/api/runs/{run_id}/telemetry.csv").text)))
            status = api.get("/api/run").json()
            # A graceful shut-down during a run aborts it and lets it come to rest first.
            last = api.post("/api/run", json={"profile_id": "ror-9g", "trainee": "Lt. Late"})
            assert last.status_code == 202
            time.sleep(0.5)
    finally:
        second.stop()
    stored = rows[1:]
    assert record["summary"]["frames"] == len(stored) > 0
    # Kept up to the last flush before the kill: at most about a second lost.
    assert float(stored[-1][0]) >= received[-1]["t"] - 2 * FLUSH_S
    for row, frame in zip(stored, received, strict=False):
        assert_row_is_frame(row, frame)
    ended = datetime.fromisoformat(record["ended_at"]).timestamp()
    assert killed_at - 2 * FLUSH_S - 0.2 <= ended <= killed_at
    assert status["state"] == "idle" and status["run"] is None
    with Store(db) as store:
        shut = store.get_run(last.json()["run"]["run_id"])
    assert (shut.outcome, shut.aborted_by) == ("aborted", "console")
    assert shut.abort_reason == "the console is shutting down"
    # The killed console's motion process brought its arm to rest on its own, then ended.
    wait_for(lambda: not os.path.exists(f"/proc/{orphan}"), 40.0, "the orphaned motion process")


def test_a_console_whose_motion_process_dies_says_so_and_refuses_what_it_cannot_do(tmp_path):
    server = ServerProcess(tmp_path / "console.db")
    try:
        os.kill(motion_pid(server.proc.pid), signal.SIGKILL)
        with server.client() as api:
            wait_for(lambda: api.get("/api/health").status_code == 503, 10.0, "health to fail")
            health = api.get("/api/health").json()
            start = api.post("/api/run", json={"profile_id": "ror-9g", "trainee": "Lt. Nobody"})
            estop = api.post("/api/run/estop", json={})
            runs = api.get("/api/runs").json()
    finally:
        server.stop()
    assert (health["ok"], health["state"]) == (False, "fault")
    assert health["loop"]["scheduling"].startswith("not running: the motion process ended")
    assert start.status_code == 503, start.text
    assert "restart the console" in start.json()["detail"]
    assert estop.status_code == 503 and "the motion process" in estop.json()["detail"]
    assert runs == []  # no run record for a start that could not happen
    assert "the motion process ended (exit code -9): the machine cannot move" in server.output
    assert "Traceback" not in server.output  # and it shut down cleanly
