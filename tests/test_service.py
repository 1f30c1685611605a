"""The console service over real sockets: `centrifuge serve` in a subprocess (20x time scale, a
0.6 s watchdog), httpx for REST and the `websockets` client for telemetry.

Runs are checked against what the clients themselves received: the stored CSV must repeat the
frames a WebSocket client got, row for row and value for value.
"""

from __future__ import annotations

import csv
import io
import json
import math
import signal
import threading
import time

import httpx
import numpy as np
import pytest

from app.safety import GSTOP_REASON, HEARTBEAT_REASON
from core.library import builtin_ids, builtin_summaries
from core.machine import load_machine
from core.trajectory import csv_columns
from tests.service_harness import (
    INSTRUCTOR,
    OBSERVER,
    SAW_TOOTH,
    ServerProcess,
    assert_row_is_frame,
    run_frames,
    wait_for,
    wait_record,
)

CFS = load_machine("cfs")
G = 9.80665
WATCHDOG_S = 0.6

VALID = {
    "name": "Test ramp",
    "machine": "cfs",
    "baseline_g": 1.4,
    "segments": [
        {"type": "ramp", "to_g": 4.0, "rate_g_s": 1.0},
        {"type": "hold", "duration_s": 5.0},
    ],
}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = ServerProcess(tmp_path_factory.mktemp("console") / "console.db", watchdog_s=WATCHDOG_S)
    yield s
    # uvicorn shuts down cleanly, then ends by the signal it caught.
    assert s.stop() == -signal.SIGTERM and "Application shutdown complete" in s.output, s.output


@pytest.fixture()
def api(server):
    with server.client("instructor") as c:
        yield c


@pytest.fixture()
def observer(server):
    with server.client("observer") as c:
        yield c


@pytest.fixture(autouse=True)
def idle_between_tests(server):
    """Every test starts and leaves the machine idle, the G-stop unknown-or-pressed."""
    yield
    with server.client() as c:
        c.post("/api/gstop", json={"pressed": True})
        c.post("/api/run/abort", json={"reason": "test cleanup"})
        server.wait_state("idle", timeout=60)


def uploaded_ids(api) -> list[str]:
    return [p["id"] for p in api.get("/api/profiles").json() if not p["builtin"]]


def start(api, profile_id="ror-9g", trainee="Lt. Test", **kw) -> httpx.Response:
    return api.post("/api/run", json={"profile_id": profile_id, "trainee": trainee, **kw})


def assert_no_gap(telemetry) -> None:
    batches = telemetry.batches()
    assert [b["seq"] for b in batches] == list(range(1, len(batches) + 1))
    assert all(b["dropped"] == 0 for b in batches)
    seqs = [f["seq"] for b in batches for f in b["frames"]]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))


def wait_phase(telemetry, phase: str, *, t_min: float = 0.0, timeout: float = 30.0) -> dict:
    def found():
        return next(
            (f for f in reversed(telemetry.frames()) if f["phase"] == phase and f["t"] >= t_min),
            None,
        )

    wait_for(found, timeout, f"phase {phase}")
    return found()


# Access.


def test_health_needs_no_token_and_says_the_loop_runs(server):
    reply = httpx.get(f"{server.base}/api/health")
    assert reply.status_code == 200
    body = reply.json()
    assert body["ok"] is True and body["state"] == "idle" and body["store_writable"] is True
    assert body["loop"]["ticks"] > 0 and body["view_running"] is True


@pytest.mark.parametrize(
    ("method", "path"),
    [
        ("GET", "/api/machine"),
        ("GET", "/api/session"),
        ("GET", "/api/profiles"),
        ("GET", "/api/profiles/ror-9g"),
        ("POST", "/api/profiles"),
        ("DELETE", "/api/profiles/u-1"),
        ("POST", "/api/profiles/ror-9g/plan"),
        ("GET", "/api/run"),
        ("POST", "/api/run"),
        ("GET", "/api/run/plan"),
        ("POST", "/api/run/hold"),
        ("POST", "/api/run/resume"),
        ("POST", "/api/run/abort"),
        ("POST", "/api/run/estop"),
        ("POST", "/api/run/reset"),
        ("POST", "/api/gstop"),
        ("POST", "/api/heartbeat"),
        ("GET", "/api/runs"),
        ("GET", "/api/runs/1"),
        ("GET", "/api/runs/1/telemetry.csv"),
        ("GET", "/api/runs/1/series"),
        ("PUT", "/api/runs/1/notes"),
        ("POST", "/api/runs/1/replay"),
        ("GET", "/view/"),
    ],
)
def test_everything_else_needs_a_valid_token(server, method, path):
    with server.client(None) as anonymous:
        reply = anonymous.request(method, path)
        assert reply.status_code == 401, reply.text
        assert reply.headers["www-authenticate"].startswith("Bearer")
        wrong = {"Authorization": "Bearer not-a-token-of-this-console"}
        assert anonymous.request(method, path, headers=wrong).status_code in (401, 403)
    assert server.state() == "idle"


def test_the_telemetry_socket_without_a_valid_token_is_closed_with_1008(server):
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    for url in ("/ws/telemetry", "/ws/telemetry?token=wrong-token-0123456789"):
        with connect(f"ws://127.0.0.1:{server.port}{url}") as ws:
            with pytest.raises(ConnectionClosed) as closed:
                ws.recv(timeout=5)
            assert closed.value.rcvd.code == 1008 and "token" in closed.value.rcvd.reason


def test_roles(server, api, observer):
    assert api.get("/api/session").json() == {"role": "instructor"}
    assert observer.get("/api/session").json() == {"role": "observer"}
    for method, path, body in [
        ("POST", "/api/run", {"profile_id": "ror-9g", "trainee": "x"}),
        ("POST", "/api/run/hold", None),
        ("POST", "/api/run/resume", None),
        ("POST", "/api/run/reset", None),
        ("POST", "/api/profiles", VALID),
        ("DELETE", "/api/profiles/ror-9g", None),
        ("POST", "/api/profiles/ror-9g/plan", None),
        ("PUT", "/api/runs/1/notes", {"notes": "x"}),
        ("POST", "/api/heartbeat", {"console_id": "c1"}),
    ]:
        reply = observer.request(method, path, json=body)
        assert reply.status_code == 403, (path, reply.text)
        assert "only the instructor" in reply.json()["detail"]
    assert server.state() == "idle" and not uploaded_ids(api)
    for path in ("/api/machine", "/api/profiles", "/api/run", "/api/runs"):
        assert observer.get(path).status_code == 200


def test_security_headers_and_no_cors(server, api):
    for path in ("/api/run", "/", "/static/index.html", "/view/?token=" + OBSERVER):
        reply = api.get(path)
        assert reply.status_code == 200, path
        assert reply.headers["x-content-type-options"] == "nosniff"
        assert reply.headers["x-frame-options"] == "SAMEORIGIN"
        assert reply.headers["content-security-policy"] == "frame-ancestors 'self'"
    preflight = api.options(
        "/api/run",
        headers={"Origin": "https://evil.example", "Access-Control-Request-Method": "POST"},
    )
    assert "access-control-allow-origin" not in preflight.headers
    reply = api.get("/api/run", headers={"Origin": "https://evil.example"})
    assert "access-control-allow-origin" not in reply.headers


def test_the_dashboard_page_is_served_without_a_token(server):
    reply = httpx.get(f"{server.base}/?token={INSTRUCTOR}")
    assert reply.status_code == 200 and "<title>Centrifuge console</title>" in reply.text
    assert httpx.get(f"{server.base}/static/index.html").text == reply.text


def test_openapi_describes_every_route(server):
    doc = httpx.get(f"{server.base}/openapi.json").json()
    paths = set(doc["paths"])
    assert paths >= {
        "/api/health", "/api/machine", "/api/profiles", "/api/profiles/{profile_id}",
        "/api/profiles/{profile_id}/plan", "/api/run", "/api/run/hold", "/api/run/resume",
        "/api/run/abort", "/api/run/estop", "/api/run/reset", "/api/gstop", "/api/heartbeat",
        "/api/runs", "/api/runs/{run_id}", "/api/runs/{run_id}/telemetry.csv",
        "/api/runs/{run_id}/notes",
    }  # fmt: skip
    upload = doc["paths"]["/api/profiles"]["post"]["requestBody"]["content"]
    ref = upload["application/json"]["schema"]["$ref"].rsplit("/", 1)[1]
    assert set(doc["components"]["schemas"][ref]["properties"]) >= {"baseline_g", "segments"}
    assert "file" in upload["multipart/form-data"]["schema"]["properties"]
    start_op = doc["paths"]["/api/run"]["post"]
    assert {"202", "401", "403", "409", "422"} <= set(start_op["responses"])


# Machine and profiles.


def test_machine_is_the_contract(api):
    assert api.get("/api/machine").json() == CFS.to_contract()


def test_profile_list_has_the_builtins_with_their_figures(api):
    listed = {p["id"]: p for p in api.get("/api/profiles").json() if p["builtin"]}
    assert sorted(listed) == builtin_ids()
    for s in builtin_summaries():
        assert listed[s.id]["peak_g"] == s.peak_g and listed[s.id]["duration_s"] == s.duration_s
    detail = api.get("/api/profiles/ror-9g").json()
    assert detail["summary"]["id"] == "ror-9g" and detail["uploaded_text"] is None
    assert detail["profile"]["segments"][0] == {"type": "ramp", "to_g": 9.0, "rate_g_s": 6.0}


def test_upload_json_body_and_files_round_trip(api):
    body = json.dumps(VALID)
    reply = api.post("/api/profiles", content=body, headers={"content-type": "application/json"})
    assert reply.status_code == 201, reply.text
    first = reply.json()["id"]
    assert reply.headers["location"] == f"/api/profiles/{first}"
    detail = api.get(f"/api/profiles/{first}").json()
    assert detail["uploaded_text"] == body
    assert detail["profile"]["segments"] == VALID["segments"]
    # 1.4 G -> 4 G at 1 G/s, 5 s hold, back to 1.4 G at the machine's default offset rate.
    assert detail["summary"]["peak_g"] == 4.0
    back = 2.6 / CFS.default_offset_rate_g_s
    assert detail["summary"]["duration_s"] == pytest.approx(2.6 + 5.0 + back, abs=1e-9)

    reply = api.post(
        "/api/profiles", files={"file": ("ramp.json", body.encode(), "application/octet-stream")}
    )
    assert reply.status_code == 201, reply.text

    table = "t_s,g,gy\n0,1.4,0\n2,3.0,0.1\n4,2.0,0\n"
    reply = api.post("/api/profiles", files={"file": ("steps.csv", table.encode(), "text/csv")})
    assert reply.status_code == 201, reply.text
    csv_profile = api.get(f"/api/profiles/{reply.json()['id']}").json()
    assert csv_profile["profile"]["name"] == "steps" and csv_profile["uploaded_text"] == table
    segment = csv_profile["profile"]["segments"][0]
    assert segment["t_s"] == [0.0, 2.0, 4.0] and segment["g"] == [1.4, 3.0, 2.0]
    assert segment["gy"] == [0.0, 0.1, 0.0]
    named = api.post(
        "/api/profiles", files={"file": ("x.csv", table.encode())}, data={"name": "Named"}
    )
    assert api.get(f"/api/profiles/{named.json()['id']}").json()["summary"]["name"] == "Named"

    ids = uploaded_ids(api)
    assert len(ids) == 4 and first in ids
    for profile_id in ids:
        assert api.delete(f"/api/profiles/{profile_id}").status_code == 204
        assert api.get(f"/api/profiles/{profile_id}").status_code == 404
    assert api.delete(f"/api/profiles/{first}").status_code == 404
    assert not uploaded_ids(api)


def issues_of(reply) -> dict[str, dict]:
    assert reply.status_code == 422, reply.text
    return {i["field"]: i for i in reply.json()["issues"]}


def test_invalid_uploads_list_every_problem_and_store_nothing(api):
    bad = {
        "name": "",
        "baseline_g": 0.5,
        "gy": "sideways",
        "segments": [
            {"type": "ramp", "to_g": 5.0, "rate_g_s": -2.0},
            {"type": "hold", "duration_s": -1.0},
            {"type": "spin"},
        ],
    }
    issues = issues_of(api.post("/api/profiles", json=bad))
    for field, value in [
        ("name", ""),
        ("baseline_g", 0.5),
        ("gy", "sideways"),
        ("segments[0].rate_g_s", -2.0),
        ("segments[1].duration_s", -1.0),
    ]:
        assert issues[field]["value"] == value and issues[field]["rule"], field
    assert any(f.startswith("segments[2]") for f in issues)

    table = "t_s,g\n0,1.4\n2,3\n1,x\n1.5,2.0\n"
    issues = issues_of(api.post("/api/profiles", files={"file": ("bad.csv", table.encode())}))
    assert issues["line 4: g"]["value"] == "x"
    assert issues["line 5: t_s"]["value"] == 1.5 and "increase" in issues["line 5: t_s"]["rule"]

    issues = issues_of(api.post("/api/profiles", files={"file": ("broken.json", b"{'a': 1")}))
    assert next(iter(issues)).startswith("line 1, column")

    # Valid as a profile, beyond this machine: located too, and not stored.
    too_much = {**VALID, "segments": [{"type": "ramp", "to_g": 12.0, "rate_g_s": 8.0}]}
    issues = issues_of(api.post("/api/profiles", json=too_much))
    assert (
        issues["segments[0].to_g"]["value"] == 12.0
        and "max G" in issues["segments[0].to_g"]["rule"]
    )
    assert issues["segments[0].rate_g_s"]["value"] == 8.0

    issues = issues_of(api.post("/api/profiles", files={"other": ("x.json", b"{}")}))
    assert "file" in issues
    reply = api.post("/api/profiles", content=b"t_s,g", headers={"content-type": "text/plain"})
    assert reply.status_code == 415
    assert not uploaded_ids(api)


def test_uploads_past_the_limit_are_refused_with_413(api):
    huge = b"t_s,g\n" + b"0,1.4\n" * 400_000  # 2.4 MB
    reply = api.post("/api/profiles", files={"file": ("huge.csv", huge)})
    assert reply.status_code == 413 and "limit" in reply.json()["detail"]

    def chunked():  # no Content-Length: the limit is enforced while reading
        for _ in range(300):
            yield b" " * 10_000

    reply = api.post(
        "/api/profiles", content=chunked(), headers={"content-type": "application/json"}
    )
    assert reply.status_code == 413
    assert not uploaded_ids(api)


def test_builtins_cannot_be_deleted(api):
    reply = api.delete("/api/profiles/ror-9g")
    assert reply.status_code == 409 and "built-in" in reply.json()["detail"]
    assert api.get("/api/profiles/ror-9g").status_code == 200
    assert api.get("/api/profiles/no-such-profile").status_code == 404


def test_plan_gives_the_report_and_a_decimated_preview(api):
    reply = api.post("/api/profiles/ror-9g/plan")
    assert reply.status_code == 200, reply.text
    report, preview = reply.json()["report"], reply.json()["preview"]
    assert report["feasible"] and report["violations"] == []
    n = len(preview["t"])
    assert 1000 <= n <= 2000 and preview["yaw_deg"] is None
    assert all(len(preview[k]) == n for k in ("g_cmd", "g", "gx", "gy", "gz", "arm_rpm"))
    assert np.all(np.diff(preview["t"]) > 0)
    # The peak pick keeps the highest G sample: the preview's peak is the report's.
    assert max(preview["g"]) == pytest.approx(report["peak_g"], abs=1e-12)
    # At 9 G on the radial curve sqrt((w^2 r / g)^2 + 1) = 9: the arm speed from closed form.
    w = math.sqrt(G * math.sqrt(9.0**2 - 1.0) / CFS.a1)
    assert max(preview["arm_rpm"]) == pytest.approx(w * 60 / (2 * math.pi), rel=2e-3)
    g = np.array(preview["g"])
    felt = np.linalg.norm([preview["gx"], preview["gy"], preview["gz"]], axis=0)
    assert np.allclose(g, felt, atol=1e-12)

    infeasible = api.post("/api/profiles", json=SAW_TOOTH).json()["id"]
    report = api.post(f"/api/profiles/{infeasible}/plan").json()["report"]
    assert not report["feasible"] and report["violations"]
    refused = start(api, infeasible)
    assert refused.status_code == 409, refused.text
    assert refused.json()["violations"] == report["violations"]
    api.delete(f"/api/profiles/{infeasible}")
    sdt = api.post("/api/profiles/sdt-2g-turn/plan")
    assert sdt.status_code == 422 and "machine" in issues_of(sdt)


# Runs.


def test_two_simultaneous_starts_give_exactly_one_202(server, api):
    before = len(api.get("/api/runs").json())
    barrier = threading.Barrier(2)
    codes = []

    def go():
        with server.client() as c:
            barrier.wait()
            codes.append(start(c, trainee="Lt. Race").status_code)

    threads = [threading.Thread(target=go) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(codes) == [202, 409]
    runs = api.get("/api/runs").json()
    assert len(runs) == before + 1 and runs[0]["trainee"] == "Lt. Race"
    assert runs[0]["outcome"] is None  # the one run, in progress
    again = start(api)
    assert again.status_code == 409 and "idle" in again.json()["detail"]


def test_a_run_watched_held_resumed_aborted_stored_and_exported(server, api):
    telemetry = server.telemetry()
    hello = telemetry.hello
    assert hello["type"] == "hello" and hello["seq"] == 0 and hello["state"] == "idle"
    assert hello["machine"] == CFS.to_contract() and hello["run"] is None
    assert hello["role"] == "instructor" and hello["time_scale"] == 20.0

    reply = start(api, "gor-0.1", trainee="Lt. Watch")
    assert reply.status_code == 202, reply.text
    run = reply.json()["run"]
    run_id = run["run_id"]
    assert run["profile_id"] == "gor-0.1" and run["started_by"] == "instructor"
    status = api.get("/api/run").json()
    assert status["state"] == "running" and status["run"] == run
    assert status["recording"]["run_id"] == run_id
    planned = api.get("/api/run/plan").json()
    assert planned["run"] == run and planned["report"]["profile"] == "GOR 0.1 G/s to 9 G"

    wait_phase(telemetry, "profile", t_min=10.0)
    assert api.post("/api/run/hold").status_code == 202
    held = wait_phase(telemetry, "hold")
    time.sleep(0.5)  # 10 s of simulated hold
    hold_frames = [f for f in telemetry.frames() if f["phase"] == "hold"]
    g_at_hold = hold_frames[0]["g"]
    assert max(f["g"] for f in hold_frames) <= g_at_hold + 0.1
    assert hold_frames[-1]["g"] == pytest.approx(hold_frames[-20]["g"], abs=0.01)
    assert api.post("/api/run/hold").status_code == 409
    assert api.post("/api/run/resume").status_code == 202
    wait_phase(telemetry, "profile", t_min=held["t"])
    assert api.post("/api/run/resume").status_code == 409

    reply = api.post("/api/run/abort", json={"reason": "pilot reports grey-out"})
    assert reply.status_code == 202
    aborted = telemetry.wait_event("aborted")
    assert aborted["by"] == "instructor" and aborted["reason"] == "pilot reports grey-out"
    ended = telemetry.wait_event("ended", timeout=60)
    assert ended["outcome"] == "aborted" and ended["run_id"] == run_id
    server.wait_state("idle")
    time.sleep(0.2)
    telemetry.close()
    assert_no_gap(telemetry)

    mine = run_frames(telemetry.frames())
    record = wait_record(api, run_id)
    assert record["outcome"] == "aborted" and record["aborted_by"] == "instructor"
    assert record["abort_reason"] == "pilot reports grey-out"
    assert record["trainee"] == "Lt. Watch" and record["started_by"] == "instructor"
    summary = record["summary"]
    assert summary["frames"] == len(mine) and summary["frames_lost"] == 0
    assert summary["peak_g"] == max(f["g"] for f in mine)
    assert summary["above_4g_s"] == pytest.approx(
        sum(f["g"] > 4.0 for f in mine) * CFS.interpolation_period_s, abs=1e-9
    )
    detail = api.get(f"/api/runs/{run_id}").json()
    assert detail["profile"]["name"] == "GOR 0.1 G/s to 9 G"
    assert detail["machine"] == CFS.to_contract()

    reply = api.get(f"/api/runs/{run_id}/telemetry.csv")
    assert reply.status_code == 200 and reply.headers["content-type"].startswith("text/csv")
    rows = list(csv.reader(io.StringIO(reply.text)))
    assert rows[0] == csv_columns(3)
    assert len(rows) - 1 == len(mine)
    for row, frame in zip(rows[1:], mine, strict=True):
        assert_row_is_frame(row, frame)

    series = api.get(f"/api/runs/{run_id}/series", params={"max_points": 500}).json()
    assert len(series["t"]) <= 500 and max(series["g"]) == summary["peak_g"]


def test_observer_aborts_and_estops_the_instructor_resets(server, api, observer):
    telemetry = server.telemetry(role="observer", via_subprotocol=True)
    assert telemetry.hello["role"] == "observer"
    assert telemetry.ws.subprotocol == "centrifuge-telemetry"
    run_id = start(api).json()["run"]["run_id"]
    assert observer.post("/api/run/abort").status_code == 202
    telemetry.wait_event("ended", timeout=60)
    record = wait_record(api, run_id)
    assert (record["outcome"], record["aborted_by"]) == ("aborted", "observer")
    assert record["abort_reason"] == "aborted by the observer"
    assert observer.post("/api/run/abort").status_code == 409  # nothing to abort

    run_id = start(api).json()["run"]["run_id"]
    wait_phase(telemetry, "profile")
    assert observer.post("/api/run/estop", json={"reason": "smoke"}).status_code == 202
    telemetry.wait_event("ended", timeout=60)
    record = wait_record(api, run_id)
    assert (record["outcome"], record["aborted_by"], record["abort_reason"]) == (
        "estopped",
        "observer",
        "smoke",
    )
    server.wait_state("estop")
    assert start(api).status_code == 409
    assert observer.post("/api/run/reset").status_code == 403
    assert api.post("/api/run/reset").status_code == 202
    server.wait_state("idle")
    telemetry.close()
    assert_no_gap(telemetry)


def test_releasing_the_g_stop_aborts_and_a_released_grip_blocks_a_start(server, api, observer):
    assert observer.post("/api/gstop", json={"pressed": True}).json()["gstop"]["pressed"] is True
    run = start(api).json()["run"]
    run_id = run["run_id"]
    telemetry = server.telemetry()
    assert telemetry.hello["run"] == run and telemetry.hello["state"] == "running"
    wait_phase(telemetry, "profile")
    reply = observer.post("/api/gstop", json={"pressed": False}).json()
    assert reply["aborted_run"] is True and reply["gstop"]["pressed"] is False
    event = telemetry.wait_event("aborted")
    assert (event["by"], event["reason"]) == ("pilot", GSTOP_REASON)
    telemetry.wait_event("ended", timeout=60)
    telemetry.close()
    record = wait_record(api, run_id)
    assert (record["outcome"], record["aborted_by"]) == ("aborted", "pilot")
    assert record["abort_reason"] == GSTOP_REASON
    server.wait_state("idle")
    refused = start(api)
    assert refused.status_code == 409 and "G-stop" in refused.json()["detail"]
    assert api.post("/api/gstop", json={"pressed": True}).status_code == 200
    assert api.get("/api/run").json()["gstop"]["pressed"] is True


def test_the_watchdog_aborts_a_run_whose_console_went_silent(server, api):
    telemetry = server.telemetry()
    reply = api.post(
        "/api/run",
        json={"profile_id": "gor-0.1", "trainee": "Lt. Dog"},
        headers={"X-Console-Id": "console-7"},
    )
    assert reply.status_code == 202 and reply.json()["run"]["console_watched"] is True
    run_id = reply.json()["run"]["run_id"]
    # Heartbeats for 2.5 watchdog periods, by REST and over the WebSocket: the run goes on.
    end = time.monotonic() + 2.5 * WATCHDOG_S
    while time.monotonic() < end:
        assert api.post("/api/heartbeat", json={"console_id": "console-7"}).json()["watched"]
        time.sleep(0.05)
        telemetry.send({"type": "heartbeat", "console_id": "console-7"})
        time.sleep(0.05)
    assert not api.post("/api/heartbeat", json={"console_id": "other"}).json()["watched"]
    status = api.get("/api/run").json()
    assert status["state"] == "running" and status["watchdog"]["watching"]
    telemetry.send({"type": "heartbeat", "console_id": "console-7"})
    last_beat = time.time()
    event = telemetry.wait_event("aborted", timeout=10)
    assert (event["by"], event["reason"]) == ("watchdog", HEARTBEAT_REASON)
    assert WATCHDOG_S - 0.05 <= event["wall"] - last_beat <= WATCHDOG_S + 0.3
    telemetry.wait_event("ended", timeout=60)
    record = wait_record(api, run_id)
    assert (record["aborted_by"], record["abort_reason"]) == ("watchdog", HEARTBEAT_REASON)
    telemetry.send({"type": "nonsense"})
    wait_for(lambda: any(m["type"] == "error" for m in telemetry.messages), 5.0)
    telemetry.close()


def test_a_slow_client_is_told_what_it_lost_and_the_others_see_no_gap(server, api):
    normal = server.telemetry()
    slow = server.telemetry(slow=True)
    assert slow.hello["type"] == "hello"
    slow.paused.set()
    start(api, "gor-0.1")
    time.sleep(3.5)  # frames pile up behind its full socket buffers, then its 2 s queue fills
    slow.paused.clear()
    time.sleep(0.5)
    api.post("/api/run/abort")
    normal.wait_event("ended", timeout=60)
    time.sleep(0.3)
    normal.close()
    slow.close()
    assert_no_gap(normal)
    batches = slow.batches()
    lost = sum(b["dropped"] for b in batches)
    assert lost > 0
    # Each message's `dropped` is exactly the gap before its first frame.
    last = None
    for batch in batches:
        if last is not None and batch["frames"]:
            assert batch["frames"][0]["seq"] - last - 1 == batch["dropped"]
        last = batch["frames"][-1]["seq"] if batch["frames"] else last
    assert max(len(b["frames"]) for b in batches) <= 500  # a backlog comes in parts
    assert [b["seq"] for b in batches] == list(range(1, len(batches) + 1))


@pytest.fixture()
def recorded(server, api) -> dict:
    """The newest run record with an outcome (one is flown when no test has yet)."""
    runs = [r for r in api.get("/api/runs").json() if r["outcome"]]
    if runs:
        return runs[0]
    run_id = start(api).json()["run"]["run_id"]
    api.post("/api/run/abort")
    return wait_record(api, run_id)


def test_notes_runs_list_and_unknown_runs(api, observer, recorded):
    runs = [recorded]
    run_id = recorded["id"]
    assert api.put(f"/api/runs/{run_id}/notes", json={"notes": "good strain"}).status_code == 204
    assert observer.get(f"/api/runs/{run_id}").json()["run"]["notes"] == "good strain"
    mine = api.get("/api/runs", params={"trainee": runs[0]["trainee"], "limit": 1}).json()
    assert [r["id"] for r in mine] == [run_id]
    for path in ("/api/runs/999999", "/api/runs/999999/telemetry.csv"):
        assert api.get(path).status_code == 404
    assert api.put("/api/runs/999999/notes", json={"notes": ""}).status_code == 404
    issues = issues_of(api.get("/api/runs", params={"limit": 0}))
    assert issues["limit"]["value"] == "0"


def test_a_recorded_run_replays_in_the_3d_view(api, observer, recorded):
    run = recorded
    reply = api.post(f"/api/runs/{run['id']}/replay")
    assert reply.status_code == 200, reply.text
    frames = run["summary"]["frames"]
    assert 0 < reply.json()["samples"] <= frames and reply.json()["run_id"] == run["id"]
    assert observer.post(f"/api/runs/{run['id']}/replay").status_code == 403
    assert api.post("/api/runs/999999/replay").status_code == 404


def test_tokens_never_appear_in_the_logs(server):
    telemetry = server.telemetry()  # ?token= in the URL: uvicorn logs the WebSocket's request
    assert telemetry.hello["type"] == "hello"
    telemetry.close()
    with server.client(None) as anonymous:
        assert anonymous.get(f"/view/?token={INSTRUCTOR}").status_code == 200
        assert anonymous.get(f"/?token={OBSERVER}").status_code == 200
        wrong = {"Authorization": f"Bearer {INSTRUCTOR}x"}
        assert anonymous.get("/api/run", headers=wrong).status_code == 401
    time.sleep(0.3)
    out = server.output
    assert "/ws/telemetry?token=[redacted]" in out  # the line is logged, the token is not
    assert INSTRUCTOR not in out and OBSERVER not in out
