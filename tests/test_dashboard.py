"""The dashboard (static/) in headless Chromium, driven by Playwright, against a real console:
`centrifuge serve` in a subprocess at 20x time scale with a temporary database.

What the page shows is checked against the server itself (its REST answers read with httpx, its
run records), closed forms (a ramp's peak G), and the pixels of the canvases. Screenshots go to
test-artifacts/.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.browser import ARTIFACTS, chromium
from tests.service_harness import INSTRUCTOR, OBSERVER, SAW_TOOTH, ServerProcess, wait_for

WATCHDOG_S = 2.0
TIMEOUT_MS = 15_000

LONG_HOLD = {
    "name": "Long hold at 3 G",
    "machine": "cfs",
    "baseline_g": 1.4,
    "segments": [
        {"type": "ramp", "to_g": 3.0, "rate_g_s": 1.0},
        {"type": "hold", "duration_s": 600.0},
    ],
}

# Reads a canvas: a hash of its pixels, how many are lit (drawn on the dark background) and how
# many are the alarm red (#ff4d4d) of limits and violations.
CANVAS_PIXELS = """(canvas) => {
  const d = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
  let hash = 0, lit = 0, red = 0;
  for (let i = 0; i < d.length; i += 4) {
    hash = (hash * 31 + d[i] + 7 * d[i + 1] + 13 * d[i + 2]) % 1000000007;
    if (d[i] + d[i + 1] + d[i + 2] > 250) lit++;
    if (d[i] > 220 && d[i + 1] < 110 && d[i + 2] < 110) red++;
  }
  return {hash, lit, red};
}"""


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = ServerProcess(
        tmp_path_factory.mktemp("dashboard") / "console.db", time_scale=20.0, watchdog_s=WATCHDOG_S
    )
    yield s
    assert s.proc.poll() is None, f"the console died during the tests:\n{s.output[-3000:]}"
    s.stop()


@pytest.fixture(scope="module")
def api(server):
    with server.client("instructor") as client:
        yield client


@pytest.fixture(scope="module")
def long_hold(api) -> str:
    reply = api.post("/api/profiles", json=LONG_HOLD)
    assert reply.status_code == 201, reply.text
    return reply.json()["id"]


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


class Tab:
    """A page in its own browser context, with what it requested and every script error."""

    def __init__(self, browser, server, viewport=(1600, 1000)):
        self.server = server
        self.context = browser.new_context(
            viewport={"width": viewport[0], "height": viewport[1]}, accept_downloads=True
        )
        # The 3D view is left out unless a test asks for it: software WebGL would compete for the
        # two cores with the console's real-time loop.
        self.show_view(False)
        self.page = self.context.new_page()
        self.page.set_default_timeout(TIMEOUT_MS)
        self.urls: list[str] = []
        self.errors: list[str] = []
        self.page.on("request", lambda r: self.urls.append(r.url))
        self.page.on("websocket", lambda ws: self.urls.append(ws.url))
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))

    def show_view(self, show: bool) -> None:
        # Every document runs init scripts, also those without storage (about:blank).
        value = "yes" if show else "no"
        self.context.add_init_script(
            f"try {{ localStorage.setItem('centrifuge.show-view', '{value}'); }} catch {{}}"
        )

    def open(self, token: str | None = None, role: str | None = None) -> None:
        query = f"?token={token}" if token else ""
        self.page.goto(f"{self.server.base}/{query}")
        if role:
            self.page.wait_for_selector(f"#role:text-is('{role}')")
            self.page.wait_for_selector("#link:text-is('live')")

    def text(self, selector: str) -> str:
        return self.page.inner_text(selector)

    def wait_text(self, selector: str, pattern: str) -> None:
        self.page.wait_for_function(
            "([s, p]) => new RegExp(p).test(document.querySelector(s)?.textContent ?? '')",
            arg=[selector, pattern],
        )

    def pixels(self, selector: str) -> dict:
        return self.page.eval_on_selector(selector, CANVAS_PIXELS)

    def shot(self, name: str) -> None:
        ARTIFACTS.mkdir(exist_ok=True)
        self.page.screenshot(path=str(ARTIFACTS / f"dashboard_{name}.png"))

    def close(self) -> None:
        self.context.close()
        assert not self.errors, f"script errors on the page: {self.errors}"


@pytest.fixture
def tab(browser, server):
    t = Tab(browser, server)
    yield t
    t.close()


def select_profile(tab: Tab, profile_id: str, *, feasible: bool = True) -> None:
    tab.page.click(f"#profile-list li[data-profile='{profile_id}'] button")
    tab.page.wait_for_selector(f"#plan-verdict[data-feasible='{str(feasible).lower()}']")


def start_from_page(tab: Tab, profile_id: str, trainee: str) -> int:
    select_profile(tab, profile_id)
    tab.page.fill("#trainee", trainee)
    tab.page.wait_for_selector("#start:enabled")
    tab.page.click("#start")
    tab.wait_text("#state", "^running$")
    tab.wait_text("#run-id", r"^\d+$")
    return int(tab.text("#run-id"))


def record(api: httpx.Client, run_id: int) -> dict:
    wait_for(lambda: api.get(f"/api/runs/{run_id}").json()["run"]["outcome"], 10.0, "outcome")
    return api.get(f"/api/runs/{run_id}").json()["run"]


def wait_idle(tab: Tab, api: httpx.Client) -> None:
    tab.wait_text("#state", "^idle$")
    wait_for(lambda: api.get("/api/run").json()["state"] == "idle", 10.0, "idle")


# Logging in.


def test_a_login_url_leaves_no_token_in_the_address_bar_or_any_request(tab, server):
    tab.open(INSTRUCTOR, role="instructor")
    assert "token" not in tab.page.url and tab.page.url == f"{server.base}/"
    assert tab.page.evaluate("sessionStorage.getItem('centrifuge.token')") == INSTRUCTOR
    # Everything after the first navigation (scripts, API, the telemetry WebSocket) carries the
    # token in a header or a subprotocol, not in its URL.
    assert tab.urls[0].endswith(f"?token={INSTRUCTOR}")
    assert not [u for u in tab.urls[1:] if INSTRUCTOR in u]
    assert any(u.endswith("/ws/telemetry") for u in tab.urls)
    assert tab.page.is_visible("#start") and tab.page.is_visible("#profile-upload")
    # A reload stays logged in (this tab's sessionStorage), still without the token in the URL.
    tab.page.reload()
    tab.page.wait_for_selector("#role:text-is('instructor')")
    assert "token" not in tab.page.url


def test_a_typed_token_logs_in_and_a_wrong_one_is_refused(tab, api):
    tab.open()
    tab.page.wait_for_selector("#login-token")
    assert tab.page.is_hidden("#app")
    tab.page.fill("#login-token", "not-the-token-0123456789")
    tab.page.press("#login-token", "Enter")
    tab.wait_text("#login-error", "refused")
    assert tab.page.is_hidden("#app")
    tab.page.fill("#login-token", OBSERVER)
    tab.page.click("#login-form button[type=submit]")
    tab.page.wait_for_selector("#role:text-is('observer')")
    assert "token" not in tab.page.url and OBSERVER not in " ".join(tab.urls)
    tab.page.click("#logout")
    tab.page.wait_for_selector("#login-token")
    assert tab.page.evaluate("sessionStorage.getItem('centrifuge.token')") is None
    # Logged in again (as the instructor), the page answers a file once, not once per login.
    tab.page.fill("#login-token", INSTRUCTOR)
    tab.page.press("#login-token", "Enter")
    tab.page.wait_for_selector("#role:text-is('instructor')")
    before = len(api.get("/api/profiles").json())
    data = json.dumps({**LONG_HOLD, "name": "Uploaded once"}).encode()
    tab.page.set_input_files(
        "#profile-upload", {"name": "once.json", "mimeType": "application/json", "buffer": data}
    )
    tab.page.wait_for_selector("#plan-verdict[data-feasible='true']")
    names = [p["name"] for p in api.get("/api/profiles").json()]
    assert len(names) == before + 1 and names.count("Uploaded once") == 1


# The browser's ring buffer of live telemetry.

RING_WINDOW = """async ([t, v, merge, from]) => {
  const { EnvelopeRing } = await import("/static/ring.js");
  const ring = new EnvelopeRing({ channels: 1, bucketS: 0.1, capacity: 64 });
  for (let i = 0; i < t.length; i++) ring.push(t[i], [v[i] === null ? NaN : v[i]], 0);
  const xs = new Float64Array(128), ys = [new Float64Array(128)], phases = new Uint8Array(128);
  const n = ring.window(from, xs, ys, phases, merge);
  return { x: Array.from(xs.slice(0, n)), y: Array.from(ys[0].slice(0, n)) };
}"""


@pytest.mark.parametrize("merge", [1, 3])
def test_the_ring_buffer_keeps_each_groups_extremes_in_the_order_they_came(tab, merge):
    rng = np.random.default_rng(merge)
    t = np.arange(2000) * 0.005 + 0.0025  # 10 s of 5 ms frames
    v = np.cumsum(rng.normal(size=t.size))
    v[1500:1560] = np.nan  # 0.3 s without a value: a gap
    tab.open()
    start = t[-1] - 5.0
    got = tab.page.evaluate(
        RING_WINDOW, [t.tolist(), [None if np.isnan(x) else x for x in v], merge, start]
    )
    # What the window must hold, from the samples themselves: the buckets of 0.1 s from the
    # window's start (the ring keeps 64), grouped `merge` at a time, each group's min and max
    # (float32, as stored) in the order they happened.
    bucket = np.floor(t / 0.1).astype(int)
    kept = bucket >= max(np.floor(start / 0.1), bucket[-1] - 63)
    expected = []
    for group in np.unique(bucket[kept] // merge):
        values = np.float32(v[kept][bucket[kept] // merge == group])
        if np.all(np.isnan(values)):
            expected += [np.nan, np.nan]
            continue
        lo, hi = np.nanargmin(values), np.nanargmax(values)
        pair = [values[lo], values[hi]] if lo <= hi else [values[hi], values[lo]]
        expected += [float(x) for x in pair]
    assert np.array_equal(np.array(got["y"], dtype=float), expected, equal_nan=True)
    assert np.all(np.diff(got["x"]) > 0)


SDT_CHANNELS = """async (machine) => {
  const charts = await import("/static/charts.js");
  const { machineLimits } = await import("/static/limits.js");
  const limits = machineLimits(machine);
  const angles = charts.chartSpecs(machine, limits, "plan").find((s) => s.id === "angles");
  const frame = {
    g_cmd: null, g: 1, gx: 0, gy: 0, gz: 1, q: [0, 0.1, 0.2, 0.3], dq: [Math.PI, 0, 0, 0],
    w: [0, 0, 0], coupling: [0, 0, 0],
  };
  const values = charts.frameValues(frame, charts.axisIndex(machine), new Float64Array(15));
  return {
    keys: angles.traces.map((t) => t.key),
    live: angles.traces.map((t) => values[t.channel]),
    rpm: values[charts.CHANNEL.armRpm],
    armMaxRpm: limits.armMaxRpm,
  };
}"""


def test_an_sdt_plots_yaw_and_reads_each_angle_from_its_own_joint(tab):
    sdt = json.loads(
        subprocess.check_output([sys.executable, "-m", "app", "machine", "sdt", "--json"])
    )
    tab.open()
    got = tab.page.evaluate(SDT_CHANNELS, sdt)
    assert got["keys"] == ["roll_deg", "pitch_deg", "yaw_deg"]  # the Series fields
    # SDT joints: q1 arm, q2 yaw, q3 roll, q4 pitch (the paper's numbering).
    assert got["live"] == pytest.approx(np.degrees([0.2, 0.3, 0.1]))
    assert got["rpm"] == pytest.approx(30.0)  # pi rad/s
    assert got["armMaxRpm"] == pytest.approx(sdt["axes"][0]["max_vel_deg_s"] / 6.0)


# Profiles.


def test_an_uploaded_profile_shows_its_plan_preview_and_report(tab, api):
    ramp = {
        "name": "Ramp to 5 G",
        "baseline_g": 1.4,
        "segments": [
            {"type": "ramp", "to_g": 5.0, "rate_g_s": 1.0},
            {"type": "hold", "duration_s": 10.0},
        ],
    }
    tab.open(INSTRUCTOR, role="instructor")
    tab.page.set_input_files(
        "#profile-upload",
        {"name": "ramp.json", "mimeType": "application/json", "buffer": json.dumps(ramp).encode()},
    )
    tab.page.wait_for_selector("#plan-verdict[data-feasible='true']")
    stored = {p["name"]: p for p in api.get("/api/profiles").json()}["Ramp to 5 G"]
    item = tab.page.inner_text(f"#profile-list li[data-profile='{stored['id']}']")
    assert "Ramp to 5 G" in item and "5.0 G" in item
    # The peak G of a ramp to 5 G and a hold is 5 G (the planner tracks G exactly there).
    report = tab.text("#preflight")
    assert re.search(r"Peak G\s+5\.000", report), report
    assert "violation" not in report
    canvases = tab.page.query_selector_all("#preview-charts canvas")
    assert len(canvases) == 4  # G, Gx/Gy/Gz, arm, gondola angles (a CFS has no yaw)
    for canvas in canvases:
        seen = canvas.evaluate(CANVAS_PIXELS)
        assert seen["lit"] > 200 and seen["red"] == 0, seen
    tab.page.fill("#trainee", "Goose")
    tab.page.wait_for_selector("#start:enabled")
    tab.shot("preview_feasible")

    # An infeasible plan: NOT FEASIBLE, the server's violations listed, red marks on the
    # preview, and no start.
    api_id = api.post("/api/profiles", json=SAW_TOOTH).json()["id"]
    expected = api.post(f"/api/profiles/{api_id}/plan").json()["report"]["violations"]
    tab.page.reload()
    tab.page.wait_for_selector(f"#profile-list li[data-profile='{api_id}']")
    select_profile(tab, api_id, feasible=False)
    shown = tab.page.locator("#preflight .violation").all_inner_texts()
    assert shown == [v["message"] for v in expected]
    assert tab.page.inner_text("#plan-verdict").endswith("NOT FEASIBLE")
    canvases = tab.page.query_selector_all("#preview canvas")
    assert sum(c.evaluate(CANVAS_PIXELS)["red"] for c in canvases) > 50
    tab.page.fill("#trainee", "Goose")
    assert tab.page.is_disabled("#start")
    assert "not feasible" in tab.text("#start-hint")
    tab.shot("preview_infeasible")
    # The uploaded profile can be deleted from the page.
    tab.page.once("dialog", lambda dialog: dialog.accept())
    tab.page.click("#profile-delete")
    tab.page.wait_for_selector(f"#profile-list li[data-profile='{api_id}']", state="detached")
    assert api.get(f"/api/profiles/{api_id}").status_code == 404


BAD_JSON = {
    "name": "bad",
    "baseline_g": 0.5,
    "segments": [
        {"type": "ramp", "to_g": 4.0, "rate_g_s": -1.0},
        {"type": "hold", "duration_s": -3.0},
        {"type": "wiggle"},
    ],
}
# Line 3: not a number; line 5: time going back; line 6: above the CFS's 10 G (the machine's
# check, after parsing); line 7 too fast an onset from line 6 as well.
BAD_CSV = "t_s,g\n0,1.4\n1,abc\n2,2.0\n1.5,2.5\n4,12\n5,1.4\n"


def upload_errors(tab: Tab, name: str, data: bytes, mime: str) -> None:
    tab.page.set_input_files("#profile-upload", {"name": name, "mimeType": mime, "buffer": data})
    tab.page.wait_for_selector("#upload-errors [role=alert]")


def test_invalid_uploads_show_each_error_beside_its_field_or_line(tab, api):
    before = len(api.get("/api/profiles").json())
    tab.open(INSTRUCTOR, role="instructor")

    data = json.dumps(BAD_JSON, indent=2).encode()
    issues = api.post("/api/profiles", files={"file": ("bad.json", data)}).json()["issues"]
    assert len(issues) == 4
    upload_errors(tab, "bad.json", data, "application/json")
    for issue in issues:
        row = tab.page.locator(f"#upload-errors tr[data-field='{issue['field']}']")
        assert "has-issue" in row.get_attribute("class")
        assert issue["rule"] in row.inner_text(), issue
    assert tab.page.locator("#upload-errors tr.has-issue").count() == 4
    tab.shot("upload_json_errors")

    data = BAD_CSV.encode()
    reply = api.post("/api/profiles", files={"file": ("bad.csv", data)})
    issues = reply.json()["issues"]
    # The parser's issues: line 3 and line 5.
    assert {i["field"] for i in issues} == {"line 3: g", "line 5: t_s"}
    upload_errors(tab, "bad.csv", data, "text/csv")
    for issue in issues:
        line = re.match(r"line (\d+)", issue["field"])[1]
        row = tab.page.locator(f"#upload-errors tr[data-line='{line}']")
        assert issue["rule"] in row.inner_text(), issue
    # Fixed, the same table parses, and the machine's objections are located at lines too.
    fixed = BAD_CSV.replace("1,abc", "1,1.8").replace("1.5,2.5", "3,2.5").encode()
    issues = api.post("/api/profiles", files={"file": ("high.csv", fixed)}).json()["issues"]
    assert {i["field"] for i in issues} == {"line 6: g", "line 7: g"}, issues
    upload_errors(tab, "high.csv", fixed, "text/csv")
    six = tab.page.inner_text("#upload-errors tr[data-line='6']")
    assert "above this machine's max G of 10 G" in six and "max onset" in six
    assert "max onset" in tab.page.inner_text("#upload-errors tr[data-line='7']")
    assert tab.page.locator("#upload-errors tr.has-issue").count() == 2
    tab.shot("upload_csv_errors")

    broken = b'{"name": "x",\n  "baseline_g": 1.4,,\n}'
    upload_errors(tab, "broken.json", broken, "application/json")
    syntax = tab.page.locator("#upload-errors .syntax-issue")
    assert syntax.get_attribute("data-line") == "2" and "^" in syntax.inner_text()
    # Nothing was stored.
    assert len(api.get("/api/profiles").json()) == before
    tab.page.reload()
    tab.page.wait_for_selector("#profile-list li")
    assert tab.page.locator("#profile-list li").count() == before


# Runs.


def test_a_run_streams_live_charts_and_the_abort_button_stops_it(tab, api, long_hold):
    tab.open(INSTRUCTOR, role="instructor")
    g_chart = "#live-charts [data-chart='g'] canvas"
    idle_pixels = tab.pixels(g_chart)
    run_id = start_from_page(tab, long_hold, "Iceman")
    # The ramp to 3 G: the readout follows the machine.
    tab.page.wait_for_function("Number(document.querySelector('#g-actual').textContent) > 2.0")
    running = api.get("/api/run").json()
    assert running["run"]["run_id"] == run_id and running["run"]["console_watched"]
    assert running["latest"]["g"] > 1.5
    first = tab.pixels(g_chart)
    time.sleep(0.3)
    second = tab.pixels(g_chart)
    assert idle_pixels["hash"] != first["hash"] != second["hash"], "the G chart does not move"
    assert first["lit"] > 500
    for canvas in tab.page.query_selector_all("#live-charts canvas"):
        assert canvas.evaluate(CANVAS_PIXELS)["lit"] > 300
    assert tab.text("#phase") in ("profile", "spinup")
    assert re.fullmatch(r"\d+ frames/s", tab.text("#telemetry-rate"))
    # At 20x the loop is a simulation: a normal thread, and the page shows the server's reason.
    scheduling = tab.page.locator("#loop-scheduling")
    assert scheduling.text_content() == "normal"
    assert scheduling.get_attribute("title") == running["loop"]["scheduling"]
    assert "simulation" in running["loop"]["scheduling"]
    # The page's heartbeats keep the watched run going past the watchdog's time-out.
    time.sleep(WATCHDOG_S * 1.5)
    state = api.get("/api/run").json()["state"]
    assert state == "running", api.get(f"/api/runs/{run_id}").json()["run"]
    tab.shot("run_live")

    tab.page.click("#hold")
    tab.wait_text("#phase", "^hold$")
    assert tab.page.is_disabled("#hold") and tab.text("#remaining") == "held"
    tab.page.click("#resume")
    tab.wait_text("#phase", "^profile$")
    tab.page.click("#abort")
    tab.wait_text("#phase", "^abort|spindown$")
    wait_idle(tab, api)
    run = record(api, run_id)
    assert run["outcome"] == "aborted" and run["aborted_by"] == "instructor"
    assert run["abort_reason"] == "Abort button on the dashboard"
    row = tab.page.locator(f"#runs tr[data-run='{run_id}'][data-outcome='aborted']")
    row.wait_for()
    assert "Abort button on the dashboard" in row.inner_text()
    assert LONG_HOLD["name"] in row.inner_text()
    assert not [u for u in tab.urls[1:] if INSTRUCTOR in u]


def test_escape_aborts_and_the_history_shows_the_recorded_run(tab, api, long_hold):
    tab.open(INSTRUCTOR, role="instructor")
    run_id = start_from_page(tab, long_hold, "Viper")
    tab.page.wait_for_function("Number(document.querySelector('#g-actual').textContent) > 1.5")
    tab.page.focus("#trainee")  # Escape aborts from a text field too
    tab.page.keyboard.press("Escape")
    wait_idle(tab, api)
    run = record(api, run_id)
    assert run["outcome"] == "aborted" and run["abort_reason"] == "Escape key on the dashboard"
    row = tab.page.locator(f"#runs tr[data-run='{run_id}'][data-outcome='aborted']")
    row.wait_for()
    assert "Viper" in row.inner_text() and "Escape key on the dashboard" in row.inner_text()

    # The recorded run: plots, notes, CSV.
    row.click()
    tab.page.wait_for_selector("#run-detail canvas")
    for canvas in tab.page.query_selector_all("#run-detail canvas"):
        assert canvas.evaluate(CANVAS_PIXELS)["lit"] > 200
    assert f"{run['summary']['peak_g']:.3f}" in tab.text("#run-detail")
    tab.page.fill("#run-notes", "Good straining manoeuvre; aborted on request.")
    tab.page.click("#save-notes")
    tab.wait_text("#notes-status", "Saved")
    notes = api.get(f"/api/runs/{run_id}").json()["run"]["notes"]
    assert notes == "Good straining manoeuvre; aborted on request."
    with tab.page.expect_download() as download:
        tab.page.click("#download-csv")
    text = Path(download.value.path()).read_text()
    assert text == api.get(f"/api/runs/{run_id}/telemetry.csv").text
    assert text.startswith("t,phase,segment,g_cmd,g,gx,gy,gz,q1,q2,q3")
    tab.shot("history")


def test_an_observer_sees_no_instructor_controls_but_can_abort(browser, server, api, long_hold):
    tab = Tab(browser, server)
    try:
        tab.open(OBSERVER, role="observer")
        for hidden in ("#start", "#hold", "#resume", "#trainee", "#profile-upload", "#reset"):
            assert tab.page.is_hidden(hidden), hidden
        assert tab.page.is_visible("#abort") and tab.page.is_enabled("#abort")
        assert tab.page.is_visible("#estop")
        started = api.post("/api/run", json={"profile_id": long_hold, "trainee": "Hollywood"})
        assert started.status_code == 202, started.text
        run_id = started.json()["run"]["run_id"]
        tab.wait_text("#state", "^running$")
        tab.wait_text("#run-trainee", "^Hollywood$")
        tab.page.locator(f"#runs tr[data-run='{run_id}']").wait_for()
        tab.page.locator(f"#runs tr[data-run='{run_id}']").click()
        tab.page.wait_for_selector("#run-notes")
        assert tab.page.is_hidden("#save-notes") or not tab.page.query_selector("#save-notes")
        assert tab.page.get_attribute("#run-notes", "readonly") is not None
        tab.shot("observer")
        tab.page.click("#abort")
        wait_idle(tab, api)
        run = record(api, run_id)
        assert run["outcome"] == "aborted" and run["aborted_by"] == "observer"
    finally:
        tab.close()


def test_estop_holds_the_machine_until_reset(tab, api):
    tab.open(INSTRUCTOR, role="instructor")
    assert tab.page.is_hidden("#reset")
    tab.page.click("#estop")
    tab.wait_text("#state", "^estop$")
    assert api.get("/api/run").json()["state"] == "estop"
    tab.page.wait_for_selector("#reset:visible")
    assert tab.page.is_disabled("#start")
    tab.page.click("#reset")
    wait_idle(tab, api)
    tab.page.wait_for_selector("#reset", state="hidden")


def test_closing_the_page_mid_run_lets_the_watchdog_abort_it(browser, server, api, long_hold):
    tab = Tab(browser, server)
    try:
        tab.open(INSTRUCTOR, role="instructor")
        run_id = start_from_page(tab, long_hold, "Jester")
    finally:
        tab.close()  # mid-stream: the console's writes now meet a closed socket
    run = record(api, run_id)
    assert run["outcome"] == "aborted" and run["abort_reason"] == "console heartbeat lost"
    wait_for(lambda: api.get("/api/run").json()["state"] == "idle", 10.0, "idle")
    # Regression: `centrifuge serve` died of SIGPIPE (-13) when a browser closed mid-write.
    assert server.proc.poll() is None


@pytest.mark.parametrize("size", [(1920, 1080), (1366, 768)])
def test_abort_stays_in_view_on_a_console_and_a_laptop(browser, server, size):
    tab = Tab(browser, server, viewport=size)
    try:
        tab.open(INSTRUCTOR, role="instructor")
        select_profile(tab, "ror-9g")
        tab.page.evaluate("window.scrollTo(0, 0)")
        tab.shot(f"layout_{size[0]}x{size[1]}")
        width = tab.page.evaluate("document.documentElement.scrollWidth")
        assert width <= size[0], "the page scrolls sideways"
        for selector in ("#runs", "#profile-upload", "#live-charts"):
            tab.page.locator(selector).scroll_into_view_if_needed()
            box = tab.page.locator("#abort").bounding_box()
            assert box is not None and box["y"] >= 0 and box["y"] + box["height"] <= size[1]
    finally:
        tab.close()


def test_the_3d_view_loads_beside_the_charts_without_a_token_in_its_url(browser, server):
    tab = Tab(browser, server, viewport=(1920, 1080))
    try:
        tab.show_view(True)
        tab.open(INSTRUCTOR, role="instructor")
        # viser's page came through the proxy on the cookie the dashboard's fetch had set (its
        # rendering is test_view_proxy's business: software WebGL takes seconds here).
        tab.page.wait_for_function(
            "document.querySelector('#view').contentDocument?.title === 'Viser'", polling=100
        )
        assert tab.page.is_visible("#view")
        assert tab.page.get_attribute("#view", "src") == "/view/"
        assert not [u for u in tab.urls[1:] if INSTRUCTOR in u]
    finally:
        tab.close()
