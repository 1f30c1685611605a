"""A console killed mid-run (SIGKILL) and started again on the same database; a console stopped
mid-run (SIGTERM)."""

from __future__ import annotations

import csv
import io
import time
from datetime import datetime

from app.store import Store
from tests.service_harness import ServerProcess, assert_row_is_frame, run_frames, wait_for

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
