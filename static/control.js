// Run control: start, hold, resume, abort (button and Escape), E-stop, reset; the state, phase,
// times, G-stop, loop health in the top bar and panel; the console heartbeat for a run this tab
// started (the watchdog aborts it when the heartbeats stop: app/safety.py).
//
// Abort and E-stop are never disabled: the page's idea of the state may lag the machine, and a
// refused abort (no run) costs nothing, while a refused click during a run could.

import { $, clock, fixed, h, setData, setText } from "./dom.js";
import { setStartedRun, startedRun } from "./session.js";

const HOLDABLE = new Set(["spinup", "profile"]);
const BEAT_FALLBACK_S = 0.5;

export class RunControl {
  constructor(app) {
    this.app = app;
    this.state = "idle";
    this.phase = null;
    this.activeRun = null; // ActiveRun (app/console.py) of the run in progress, if known
    this.plan = null; // that run's plan: {durationS, heldS, heldAt}
    this.lastBeat = 0;
    this.beatS = BEAT_FALLBACK_S;
    this.busy = false;
    this.gstopReleased = false;
    this.overrunsSeen = null;
    this.el = {
      state: $("#state"),
      phase: $("#phase"),
      segment: $("#segment"),
      elapsed: $("#elapsed"),
      remaining: $("#remaining"),
      gstop: $("#gstop"),
      start: $("#start"),
      hold: $("#hold"),
      resume: $("#resume"),
      abort: $("#abort"),
      estop: $("#estop"),
      reset: $("#reset"),
      trainee: $("#trainee"),
      hint: $("#start-hint"),
      error: $("#command-error"),
      alarms: $("#alarms"),
      events: $("#events"),
    };
    this.alarmText = null;
    const { el } = this;
    el.abort.addEventListener("click", () => this.abort("Abort button"));
    el.estop.addEventListener("click", () => this.estop());
    el.hold.addEventListener("click", () => this.command("hold"));
    el.resume.addEventListener("click", () => this.command("resume"));
    el.reset.addEventListener("click", () => this.command("reset"));
    el.trainee.addEventListener("input", () => this.refresh());
    $("#run-form").addEventListener("submit", (event) => {
      event.preventDefault();
      this.start();
    });
    this.onKey = (event) => {
      if (event.key === "Escape" && !event.repeat) {
        event.preventDefault();
        this.abort("Escape key");
      }
    };
    document.addEventListener("keydown", this.onKey);
    this.beatTimer = setInterval(() => this.heartbeat(), 250);
  }

  // Another document (the 3D view's frame) where Escape must abort too.
  listenForEscape(target) {
    target.addEventListener("keydown", this.onKey);
  }

  stop() {
    clearInterval(this.beatTimer);
    document.removeEventListener("keydown", this.onKey);
  }

  get instructor() {
    return this.app.role === "instructor";
  }

  // --- commands -----------------------------------------------------------------------------

  async abort(how) {
    const reason = `${how} on the dashboard`;
    try {
      await this.app.api.post("/api/run/abort", { reason });
      this.showError(null);
    } catch (error) {
      // 409: no run to abort (the page's state was behind); nothing to say.
      if (error.status !== 409) this.showError(`Abort failed: ${error.message}`);
    }
  }

  async estop() {
    try {
      await this.app.api.post("/api/run/estop", { reason: "E-STOP button on the dashboard" });
      this.showError(null);
    } catch (error) {
      this.showError(`E-stop failed: ${error.message}`);
    }
  }

  async command(name) {
    try {
      await this.app.api.post(`/api/run/${name}`);
      this.showError(null);
    } catch (error) {
      this.showError(`${name[0].toUpperCase()}${name.slice(1)} refused: ${error.message}`);
    }
  }

  async start() {
    const selection = this.app.selection;
    const trainee = this.el.trainee.value.trim();
    if (!this.canStart(selection, trainee).ok || this.busy) return;
    this.busy = true;
    this.refresh();
    try {
      const reply = await this.app.api.post("/api/run", {
        profile_id: selection.profileId,
        trainee,
        console_id: this.app.consoleId,
      });
      setStartedRun(reply.run.run_id);
      this.lastBeat = performance.now();
      this.setActiveRun(reply.run, reply.report);
      this.state = "running";
      this.showError(null);
    } catch (error) {
      const why = error.violations.length
        ? `: ${error.violations.map((v) => v.message).join("; ")}`
        : "";
      this.showError(`Start refused: ${error.message}${why}`);
    } finally {
      this.busy = false;
      this.refresh();
    }
  }

  showError(text) {
    this.el.error.hidden = !text;
    setText(this.el.error, text || "");
  }

  // --- heartbeat ----------------------------------------------------------------------------

  // Called every 250 ms and on every telemetry batch (timers are throttled in a background tab;
  // the socket's messages keep coming).
  heartbeat() {
    if (!this.instructor || this.activeRun === null) return;
    if (startedRun() !== this.activeRun.run_id) return;
    const now = performance.now();
    if (now - this.lastBeat < this.beatS * 1000) return;
    this.lastBeat = now;
    const message = { type: "heartbeat", console_id: this.app.consoleId };
    if (!this.app.link.send(message)) {
      this.app.api
        .post("/api/heartbeat", { console_id: this.app.consoleId })
        .catch((error) => this.showError(`Heartbeat failed: ${error.message}`));
    }
  }

  // --- state --------------------------------------------------------------------------------

  async setActiveRun(run, report = null) {
    const known = this.activeRun !== null && run !== null && this.activeRun.run_id === run.run_id;
    this.activeRun = run;
    setText($("#run-profile"), run ? run.profile : "–");
    setText($("#run-trainee"), run ? run.trainee : "–");
    setText($("#run-id"), run ? String(run.run_id) : "–");
    if (run === null) {
      this.plan = null;
      this.app.live.setPlanPeak(null);
      return;
    }
    if (report) {
      this.setPlan(report);
    } else if (!known || this.plan === null) {
      try {
        const planned = await this.app.api.get("/api/run/plan");
        if (planned.run.run_id === run.run_id) this.setPlan(planned.report);
      } catch {
        this.plan = null;
      }
    }
  }

  setPlan(report) {
    this.plan = {
      durationS: report.duration_s,
      heldS: 0, // run time spent in holds so far
      heldAt: null, // run time the present hold began
    };
    this.app.live.setPlanPeak(report.peak_g);
  }

  // GET /api/run (polled): the run, G-stop, watchdog, loop and recording.
  applyStatus(status) {
    this.beatS = Math.max(0.1, Math.min(1, status.watchdog.timeout_s / 4));
    if (!this.app.link.open && status.latest) this.app.live.showFrame(status.latest);
    if (!this.app.link.open) this.applyFrame(status.latest || { state: status.state, phase: status.phase });
    const running = status.state === "running";
    if (status.run && (!this.activeRun || this.activeRun.run_id !== status.run.run_id)) {
      this.setActiveRun(status.run);
    } else if (!status.run && this.activeRun && !running) {
      this.runEnded();
    }
    const pressed = status.gstop.pressed;
    setText(this.el.gstop, pressed === null ? "no grip" : pressed ? "held" : "RELEASED");
    setData(this.el.gstop, "level", pressed === false ? "alarm" : "ok");
    this.gstopReleased = pressed === false;
    this.renderHealth(status);
    this.refresh();
  }

  renderHealth(status) {
    const loop = status.loop;
    const p99 = $("#loop-p99");
    setText(p99, `${fixed(loop.lateness_p99_ms, 2)} ms`);
    setData(p99, "level", loop.lateness_p99_ms > 5 ? "alarm" : loop.lateness_p99_ms > 1 ? "warn" : "ok");
    setText($("#loop-max"), `${fixed(loop.lateness_max_ms, 2)} ms`);
    setText($("#loop-compute"), `${fixed(loop.compute_p99_ms, 2)} ms`);
    const overruns = $("#loop-overruns");
    setText(overruns, String(loop.overruns));
    // Warn while the count grows (a tick missed since the last poll), not for old misses.
    const growing = this.overrunsSeen !== null && loop.overruns > this.overrunsSeen;
    setData(overruns, "level", growing ? "warn" : "ok");
    this.overrunsSeen = loop.overruns;
    // A loop refused real-time priority keeps time only while the host's cores are not busy.
    const scheduling = $("#loop-scheduling");
    setText(scheduling, loop.scheduling.startsWith("SCHED_FIFO") ? "real-time" : "normal");
    scheduling.title = loop.scheduling;
    setData(scheduling, "level", loop.scheduling.includes("refused") ? "warn" : "ok");
    const rec = status.recording;
    const recording = $("#recording");
    if (rec) {
      setText(recording, `run ${rec.run_id}: ${rec.frames_written} frames${rec.frames_lost ? `, ${rec.frames_lost} lost` : ""}${rec.error ? ` (${rec.error})` : ""}`);
      setData(recording, "level", rec.error ? "alarm" : rec.frames_lost ? "warn" : "ok");
    } else {
      setText(recording, "not recording");
      setData(recording, "level", "ok");
    }
    const dog = status.watchdog;
    const watchdog = $("#watchdog");
    setText(watchdog, dog.watching ? `watching, last beat ${fixed(dog.heartbeat_age_s, 1)} s ago` : `idle (${dog.timeout_s} s)`);
    setData(watchdog, "level", dog.watching && dog.heartbeat_age_s > dog.timeout_s / 2 ? "warn" : "ok");
  }

  // The latest frame (every animation frame while telemetry flows).
  applyFrame(frame) {
    const changed = frame.state !== this.state || frame.phase !== this.phase;
    if (this.plan && frame.phase !== this.phase) {
      if (frame.phase === "hold") this.plan.heldAt = frame.t;
      else if (this.phase === "hold" && this.plan.heldAt !== null) {
        this.plan.heldS += frame.t - this.plan.heldAt;
        this.plan.heldAt = null;
      }
    }
    this.state = frame.state;
    this.phase = frame.phase;
    const { el } = this;
    setText(el.state, frame.state);
    setData(el.state, "state", frame.state);
    setText(el.phase, frame.phase || "–");
    setData(document.body, "state", frame.state);
    const running = frame.state === "running";
    setText(el.segment, running && frame.segment >= 0 ? String(frame.segment) : "–");
    setText(el.elapsed, running ? clock(frame.t) : "–");
    setText(el.remaining, running ? this.remaining(frame) : "–");
    this.renderAlarms(frame.alarms || []);
    if (changed) this.refresh();
  }

  remaining(frame) {
    if (frame.phase === "hold") return "held";
    if (frame.phase === "abort" || frame.phase === "estop") return "stopping";
    if (!this.plan) return "–";
    // After a hold the rest of the plan runs later by the time held (about: resuming replans).
    const left = clock(Math.max(0, this.plan.durationS + this.plan.heldS - frame.t));
    return this.plan.heldS > 0 ? `≈ ${left}` : left;
  }

  renderAlarms(alarms) {
    const text = alarms.join("\n");
    if (text === this.alarmText) return;
    this.alarmText = text;
    const list = this.el.alarms;
    list.replaceChildren(...alarms.map((a) => h("li", { class: "alarm" }, a)));
    if (!alarms.length) list.append(h("li", { class: "muted" }, "none"));
  }

  // Run events from the telemetry stream (app/runner.py RunEvent).
  applyEvents(events) {
    for (const event of events) {
      const who = event.by ? ` by ${event.by}` : "";
      const why = event.reason ? `: ${event.reason}` : "";
      const outcome = event.outcome ? ` (${event.outcome})` : "";
      const time = new Date(event.wall * 1000).toLocaleTimeString();
      const run = event.run_id === null ? "" : `run ${event.run_id} `;
      const item = h(
        "li",
        { dataset: { kind: event.kind } },
        h("time", {}, time),
        ` ${run}${event.kind}${who}${why}${outcome}`,
      );
      this.el.events.prepend(item);
      while (this.el.events.children.length > 50) this.el.events.lastChild.remove();
      if (event.kind === "ended") {
        if (this.activeRun && this.activeRun.run_id === event.run_id) this.runEnded();
        this.app.history.refresh();
      }
      if (event.kind === "started") {
        this.app.pollSoon();
        this.app.history.refresh();
      }
    }
  }

  runEnded() {
    if (this.activeRun && startedRun() === this.activeRun.run_id) setStartedRun(null);
    this.setActiveRun(null);
    this.refresh();
  }

  canStart(selection, trainee) {
    if (!this.instructor) return { ok: false, why: "" };
    if (this.state !== "idle") return { ok: false, why: `The machine is ${this.state}.` };
    if (this.gstopReleased) return { ok: false, why: "The pilot's G-stop is released." };
    if (!selection.profileId) return { ok: false, why: "Select a profile." };
    if (!selection.report) return { ok: false, why: "Waiting for the plan of the profile." };
    if (!selection.report.feasible) return { ok: false, why: "The plan is not feasible on this machine." };
    if (!trainee) return { ok: false, why: "Type the trainee's name." };
    return { ok: true, why: `Ready: ${selection.report.profile}.` };
  }

  // Which buttons show and which are enabled, from role, state, phase and selection.
  refresh() {
    const { el } = this;
    const running = this.state === "running";
    const verdict = this.canStart(this.app.selection, el.trainee.value.trim());
    el.start.disabled = !verdict.ok || this.busy;
    setText(el.hint, verdict.why);
    el.hold.disabled = !(running && HOLDABLE.has(this.phase));
    el.resume.disabled = !(running && this.phase === "hold");
    el.reset.hidden = !(this.instructor && (this.state === "estop" || this.state === "fault"));
    el.abort.disabled = false;
    setData(el.abort, "armed", running ? "yes" : "no");
  }
}
