// The instructor dashboard: log in with a token, then the profile library, run control, live
// telemetry and history of one console (the REST API under /api, the telemetry WebSocket).

import { Api } from "./api.js";
import { RunControl } from "./control.js";
import { $, fixed, setData, setText } from "./dom.js";
import { RunHistory } from "./history.js";
import { machineLimits } from "./limits.js";
import { LivePanel } from "./live.js";
import { ProfileLibrary } from "./profiles.js";
import * as session from "./session.js";
import { TelemetryLink } from "./telemetry.js";
import { View3D } from "./view3d.js";

const POLL_MS = 1000;
const SLOW_FPS = 20;
const PAINT_PERIOD_MS = 1000 / 30;

class Dashboard {
  constructor(api, role, machine) {
    this.api = api;
    this.role = role;
    this.machine = machine;
    this.limits = machineLimits(machine);
    this.consoleId = session.consoleId();
    this.selection = { profileId: null, report: null };
    document.body.dataset.role = role;
    setText($("#role"), role);
    setText($("#machine-name"), `${machine.name} (${machine.kind.toUpperCase()})`);
    for (const el of document.querySelectorAll(".instructor-only")) el.hidden = role !== "instructor";

    this.live = new LivePanel(machine, this.limits);
    this.link = new TelemetryLink(api.token, {
      onHello: (hello) => this.onHello(hello),
      onFrames: (frames) => {
        this.live.ingest(frames);
        this.control.heartbeat();
      },
      onEvents: (events) => this.control.applyEvents(events),
      onStatus: (status, detail) => this.onLink(status, detail),
    });
    this.control = new RunControl(this);
    this.library = new ProfileLibrary(this);
    this.history = new RunHistory(this);
    this.view = new View3D(this, { onDocument: (doc) => this.control.listenForEscape(doc) });
    this.rates = { at: performance.now(), frames: 0, paints: 0 };
    this.stopped = false;
    this.paintedAt = -Infinity;
    this.control.refresh();
  }

  async start() {
    this.link.connect();
    this.poll();
    this.frame();
    this.view.apply();
    await this.library.refresh().catch((error) => this.control.showError(error.message));
    await this.history.refresh(); // after the library: it names the profiles
  }

  stop() {
    this.stopped = true;
    this.link.close();
    this.control.stop();
    clearTimeout(this.pollTimer);
  }

  setSelection(selection) {
    this.selection = selection;
    this.control.refresh();
  }

  onHello(hello) {
    this.control.applyFrame({ state: hello.state, phase: null, t: 0, segment: -1, alarms: [] });
    this.control.setActiveRun(hello.run);
  }

  onLink(status, detail) {
    const link = $("#link");
    const text = { connecting: "connecting…", open: "live", closed: "reconnecting…", refused: "refused" };
    setText(link, text[status]);
    setData(link, "link", status);
    if (status === "refused") this.api.onUnauthorized({ detail });
  }

  pollSoon() {
    clearTimeout(this.pollTimer);
    this.pollTimer = setTimeout(() => this.poll(), 50);
  }

  async poll() {
    clearTimeout(this.pollTimer);
    try {
      this.control.applyStatus(await this.api.get("/api/run"));
    } catch (error) {
      if (error.status === 401) return;
      this.control.showError(`The console does not answer: ${error.message}`);
    }
    if (!this.stopped) this.pollTimer = setTimeout(() => this.poll(), POLL_MS);
  }

  // The animation-frame loop: everything that changes with the telemetry is drawn here, on
  // every other frame of a 60 Hz display. At 60 s over a chart's ~600 px a 60 Hz redraw would
  // move the traces 0.15 px, and without a GPU every changed frame is composited again in
  // software over the whole page: 30 Hz halves that cost and still reads as smooth motion.
  frame() {
    if (this.stopped) return;
    const now = performance.now();
    if (now - this.paintedAt >= PAINT_PERIOD_MS - 4) {
      this.paintedAt = now;
      if (this.live.latest) this.control.applyFrame(this.live.latest);
      this.live.render();
    }
    this.rates.paints += 1;
    if (now - this.rates.at >= 1000) this.renderLinkRates(now);
    requestAnimationFrame(() => this.frame());
  }

  renderLinkRates(now) {
    const stats = this.link.stats;
    const seconds = (now - this.rates.at) / 1000;
    const perS = (stats.frames - this.rates.frames) / seconds;
    const fps = this.rates.paints / seconds;
    this.rates = { at: now, frames: stats.frames, paints: 0 };
    setText($("#telemetry-rate"), `${perS.toFixed(0)} frames/s`);
    const paints = $("#page-fps");
    setText(paints, `${fps.toFixed(0)} fps`);
    setData(paints, "level", fps < SLOW_FPS ? "warn" : "ok");
    this.view.advise(fps < SLOW_FPS ? fps : null);
    const dropped = $("#telemetry-dropped");
    setText(dropped, `${stats.dropped}${stats.skipped ? ` (+${stats.skipped} skipped)` : ""}`);
    setData(dropped, "level", stats.dropped || stats.skipped ? "warn" : "ok");
    const lag = $("#telemetry-lag");
    setText(lag, `${fixed(stats.lagS * 1000, 0)} ms`);
    setData(lag, "level", stats.lagS > 1 ? "alarm" : stats.lagS > 0.25 ? "warn" : "ok");
  }
}

// --- login ------------------------------------------------------------------------------------

let dashboard = null;

// A dashboard that was running is left by reloading the page: every handler it set goes with
// the document (a second login must not answer one click twice).
function showLogin(message = "") {
  if (dashboard) {
    dashboard.stop();
    dashboard = null;
    session.setLoginMessage(message);
    location.reload();
    return;
  }
  $("#app").hidden = true;
  $("#login-screen").hidden = false;
  setText($("#login-error"), message);
  $("#login-token").focus();
}

async function login(token) {
  const api = new Api(token, {
    onUnauthorized: () => {
      session.forget();
      showLogin("The console refused the token: log in again.");
    },
  });
  let role;
  let machine;
  try {
    role = (await api.get("/api/session")).role;
    machine = await api.get("/api/machine");
  } catch (error) {
    if (error.status !== 401) showLogin(`Cannot log in: ${error.message}`);
    return;
  }
  session.setToken(token);
  $("#login-screen").hidden = true;
  $("#app").hidden = false;
  dashboard = new Dashboard(api, role, machine);
  await dashboard.start();
}

$("#login-form").addEventListener("submit", (event) => {
  event.preventDefault();
  const input = $("#login-token");
  const token = input.value.trim();
  input.value = "";
  if (token) login(token);
});

$("#logout").addEventListener("click", () => {
  session.forget();
  showLogin();
});

session.takeTokenFromUrl();
const saved = session.token();
if (saved) login(saved);
else showLogin(session.takeLoginMessage());
