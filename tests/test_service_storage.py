"""Storage failing under a run: the console in this process with a capped database (a full disk),
or with its database made read-only in the middle of a run."""

from __future__ import annotations

import contextlib
from pathlib import Path

import pytest

from app.auth import Tokens
from app.config import ServiceConfig
from app.service import create_app
from core.machine import load_machine
from tests.service_harness import INSTRUCTOR, OBSERVER, ServerThread, wait_for, wait_record
from tests.unwritable import immutable

CAP_BYTES = 256 * 1024


def filler(i: int, points: int) -> dict:
    """A valid profile of about 25 bytes of JSON per point (a table at 1.4 G)."""
    t = [round(0.5 * k, 1) for k in range(points)]
    return {"name": f"filler {i}", "baseline_g": 1.4, "segments": [
        {"type": "table", "t_s": t, "g": [1.4] * len(t)}
    ]}  # fmt: skip


@contextlib.contextmanager
def serving(db_path: Path, *, db_max_bytes: int | None = None):
    config = ServiceConfig(
        machine=load_machine("cfs"),
        db_path=db_path,
        tokens=Tokens(INSTRUCTOR, OBSERVER),
        time_scale=4.0,
        view=False,
        db_max_bytes=db_max_bytes,
    )
    server = ServerThread(create_app(config))
    try:
        server.wait_healthy()
        yield server
    finally:
        server.stop()


@pytest.fixture()
def console(tmp_path):
    with serving(tmp_path / "console.db", db_max_bytes=CAP_BYTES) as server:
        yield server


def storage_alarms(api) -> list[str]:
    return [a for a in api.get("/api/run").json()["alarms"] if "telemetry" in a]


def test_a_full_disk_raises_an_alarm_and_the_run_still_aborts(console):
    with console.client() as api:
        fillers: list[str] = []

        def fill(*sizes: int) -> None:
            """Upload fillers of each size (points) until the database is full."""
            for points in sizes:
                while True:
                    reply = api.post("/api/profiles", json=filler(len(fillers), points))
                    if reply.status_code != 201:
                        break
                    fillers.append(reply.json()["id"])
                assert reply.status_code == 503 and "full" in reply.json()["detail"], reply.text

        fill(1600, 400, 50, 10)  # to the cap, to the last pages
        start = {"profile_id": "ror-9g", "trainee": "Lt. Full"}
        refused = api.post("/api/run", json=start)
        assert refused.status_code == 503  # no room for the run record: nothing starts
        assert console.state() == "idle" and not api.get("/api/runs").json()

        while (reply := api.post("/api/run", json=start)).status_code == 503:
            api.delete(f"/api/profiles/{fillers.pop()}")  # room for the record
        assert reply.status_code == 202, reply.text
        run_id = reply.json()["run"]["run_id"]
        fill(10)  # full again: the next batch of telemetry cannot be stored
        wait_for(lambda: storage_alarms(api), 5.0, "the storage alarm")
        (alarm,) = storage_alarms(api)
        assert f"run {run_id}" in alarm and "full" in alarm
        status = api.get("/api/run").json()
        assert status["state"] == "running" and status["recording"]["frames_lost"] > 0

        # The abort goes ahead on a full disk; space comes back before the end, so the outcome
        # can be stored.
        assert api.post("/api/run/abort", json={"reason": "disk full"}).status_code == 202
        wait_for(lambda: api.get("/api/run").json()["phase"] == "abort", 5.0, "the abort")
        for profile_id in fillers:
            api.delete(f"/api/profiles/{profile_id}")
        console.wait_state("idle", timeout=60)
        record = wait_record(api, run_id)
        assert (record["outcome"], record["abort_reason"]) == ("aborted", "disk full")
        lost = record["summary"]["frames_lost"]
        assert lost > 0 and record["summary"]["frames"] > 0
        left = [f"run {run_id}: {lost} telemetry frame(s) were not stored"]
        wait_for(lambda: api.get("/api/run").json()["alarms"] == left, 5.0, "the final alarm")


def test_a_database_gone_read_only_mid_run_raises_alarms_and_the_run_still_aborts(tmp_path):
    db = tmp_path / "console.db"
    with serving(db) as console, console.client() as api:
        reply = api.post("/api/run", json={"profile_id": "ror-9g", "trainee": "Lt. Locked"})
        assert reply.status_code == 202, reply.text
        run_id = reply.json()["run"]["run_id"]

        def written() -> int:
            recording = api.get("/api/run").json()["recording"]
            return recording["frames_written"] if recording else 0

        wait_for(lambda: written() > 0, 10.0, "the first stored telemetry")
        # WAL mode: the run's writes go to the -wal file first, the database at checkpoints.
        with immutable(db, Path(f"{db}-wal")):
            wait_for(lambda: storage_alarms(api), 10.0, "the storage alarm")
            (alarm,) = storage_alarms(api)
            assert f"run {run_id}: telemetry not stored" in alarm
            assert api.get("/api/run").json()["state"] == "running"

            assert api.post("/api/run/abort", json={"reason": "locked"}).status_code == 202
            console.wait_state("idle", timeout=60)
            wait_for(
                lambda: "could not be closed" in " ".join(api.get("/api/run").json()["alarms"]),
                10.0,
                "the alarm that the outcome is not stored",
            )
            (alarm,) = [a for a in api.get("/api/run").json()["alarms"] if "closed" in a]
            assert f"run {run_id} (aborted)" in alarm and "interrupted at the next start" in alarm
            # Nothing else can be recorded: a start is refused before the arm moves.
            again = api.post("/api/run", json={"profile_id": "ror-9g", "trainee": "Lt. Locked"})
            assert again.status_code == 503, again.text
            assert console.state() == "idle"

    # Writable again: the next console marks the run interrupted and keeps what was stored.
    with serving(db) as console, console.client() as api:
        record = wait_record(api, run_id)
        assert record["outcome"] == "interrupted"
        assert record["summary"]["frames"] > 0
