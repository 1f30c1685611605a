// Past runs: the list with outcome, trainee, peak G and who stopped a run and why; one run's
// plots (GET /api/runs/{id}/series), alarms, instructor notes and the CSV download.

import { chartSpecs, clearSeries, drawSeries } from "./charts.js";
import { $, clock, fixed, h, localTime, replace } from "./dom.js";

const LISTED = 100;
// A run that ended gets its outcome in the record a moment later (the recorder writes it after
// its last frames): the list asks again until it is there.
const OUTCOME_RETRY_MS = 500;
const OUTCOME_RETRIES = 20;

export class RunHistory {
  constructor(app) {
    this.app = app;
    this.body = $("#runs tbody");
    this.detail = $("#run-detail");
    this.selected = null;
    this.pending = null;
    this.again = false;
    this.retries = 0;
    this.charts = null; // the shown run's chart container
  }

  // Calls in a burst (several run events at once) share one request, and one more after it if
  // any came while it was under way (it may have been answered before what they announce).
  refresh() {
    if (this.pending) {
      this.again = true;
      return this.pending;
    }
    this.pending = this.load().finally(() => {
      this.pending = null;
      if (this.again) {
        this.again = false;
        this.refresh();
      }
    });
    return this.pending;
  }

  // Runs without an outcome other than the active one: their records are not closed yet.
  awaitOutcomes(runs) {
    const active = this.app.control.activeRun;
    const open = runs.some((r) => !r.outcome && (active === null || r.id !== active.run_id));
    if (!open) {
      this.retries = 0;
    } else if (this.retries < OUTCOME_RETRIES) {
      this.retries += 1;
      setTimeout(() => this.refresh(), OUTCOME_RETRY_MS);
    }
  }

  async load() {
    let runs;
    try {
      runs = await this.app.api.get(`/api/runs?limit=${LISTED}`);
    } catch (error) {
      replace(this.body, h("tr", {}, h("td", { colspan: 7, class: "error-text" }, error.message)));
      return;
    }
    if (!runs.length) {
      replace(this.body, h("tr", {}, h("td", { colspan: 7, class: "muted" }, "No runs yet.")));
      return;
    }
    this.awaitOutcomes(runs);
    replace(
      this.body,
      runs.map((run) => {
        const stopped = run.aborted_by ? `${run.aborted_by}${run.abort_reason ? `: ${run.abort_reason}` : ""}` : "";
        const row = h(
          "tr",
          {
            tabindex: 0,
            class: run.id === this.selected ? "selected" : null,
            dataset: { run: run.id, outcome: run.outcome || "open" },
            onclick: () => this.show(run.id),
            onkeydown: (event) => {
              if (event.key === "Enter" || event.key === " ") {
                event.preventDefault();
                this.show(run.id);
              }
            },
          },
          h("td", {}, String(run.id)),
          h("td", {}, localTime(run.started_at)),
          h("td", {}, run.trainee),
          h("td", {}, this.app.library.nameOf(run.profile_id)),
          h("td", { class: "outcome" }, run.outcome || "in progress"),
          h("td", {}, fixed(run.summary.peak_g, 2)),
          h("td", { class: "reason" }, stopped),
        );
        return row;
      }),
    );
  }

  async show(runId) {
    this.selected = runId;
    for (const row of this.body.querySelectorAll("tr")) {
      row.classList.toggle("selected", row.dataset.run === String(runId));
    }
    replace(this.detail, h("p", { class: "muted" }, `Loading run ${runId}…`));
    let detail;
    let series;
    try {
      [detail, series] = await Promise.all([
        this.app.api.get(`/api/runs/${runId}`),
        this.app.api.get(`/api/runs/${runId}/series`),
      ]);
    } catch (error) {
      replace(this.detail, h("p", { class: "error-text" }, error.message));
      return;
    }
    if (this.selected !== runId) return;
    this.render(detail, series);
  }

  render(detail, series) {
    const run = detail.run;
    const s = run.summary;
    const instructor = this.app.role === "instructor";
    const notes = h("textarea", { id: "run-notes", rows: 4, maxlength: 20000, readonly: !instructor, "aria-label": "Instructor notes" });
    notes.value = run.notes;
    const saved = h("output", { class: "muted", id: "notes-status" });
    const saveNotes = async () => {
      saved.textContent = "Saving…";
      try {
        await this.app.api.put(`/api/runs/${run.id}/notes`, { notes: notes.value });
        saved.textContent = "Saved.";
      } catch (error) {
        saved.textContent = `Not saved: ${error.message}`;
      }
    };
    if (this.charts) clearSeries(this.charts);
    const charts = h("div", { class: "chart-stack" });
    this.charts = charts;
    replace(
      this.detail,
      h("h3", {}, `Run ${run.id}: ${detail.profile.name || run.profile_id}, ${run.trainee}`),
      h(
        "dl",
        { class: "facts" },
        h("div", {}, h("dt", {}, "Outcome"), h("dd", { class: "outcome" }, run.outcome || "in progress")),
        run.aborted_by ? h("div", {}, h("dt", {}, "Stopped by"), h("dd", {}, `${run.aborted_by}: ${run.abort_reason || ""}`)) : null,
        h("div", {}, h("dt", {}, "Started"), h("dd", {}, `${localTime(run.started_at)} by ${run.started_by}`)),
        h("div", {}, h("dt", {}, "Ended"), h("dd", {}, localTime(run.ended_at))),
        h("div", {}, h("dt", {}, "Peak G"), h("dd", {}, fixed(s.peak_g, 3))),
        h("div", {}, h("dt", {}, "Time above 4/6/8 G"), h("dd", {}, `${fixed(s.above_4g_s, 1)} / ${fixed(s.above_6g_s, 1)} / ${fixed(s.above_8g_s, 1)} s`)),
        h("div", {}, h("dt", {}, "Recorded"), h("dd", {}, `${clock(s.duration_s)} (${s.frames} frames${s.frames_lost ? `, ${s.frames_lost} lost` : ""})`)),
        h("div", {}, h("dt", {}, "Machine"), h("dd", {}, run.machine_name)),
      ),
      detail.alarms.length
        ? h("div", {}, h("h4", {}, "Alarms"), h("ul", { class: "alarm-changes" }, detail.alarms.map((a) => h("li", {}, `t = ${a.t.toFixed(2)} s: ${a.alarms.length ? a.alarms.join(", ") : "cleared"}`))))
        : null,
      charts,
      h("label", { for: "run-notes" }, "Instructor notes"),
      notes,
      h(
        "div",
        { class: "buttons" },
        instructor ? h("button", { type: "button", id: "save-notes", onclick: saveNotes }, "Save notes") : null,
        h("button", { type: "button", id: "download-csv", onclick: () => this.download(run.id) }, "Download CSV"),
        instructor ? h("button", { type: "button", id: "replay", onclick: () => this.replay(run.id, saved) }, "Replay in 3D view") : null,
        saved,
      ),
    );
    if (series.t.length) {
      drawSeries(charts, series, chartSpecs(this.app.machine, this.app.limits, "record"), { height: 110 });
    } else {
      charts.append(h("p", { class: "muted" }, "No telemetry was stored for this run."));
    }
  }

  // The CSV needs the bearer token, which a plain link cannot send: fetch it, then save the blob.
  async download(runId) {
    try {
      const blob = await this.app.api.get(`/api/runs/${runId}/telemetry.csv`, { expect: "blob" });
      const url = URL.createObjectURL(blob);
      const link = h("a", { href: url, download: `run-${runId}.csv`, hidden: true });
      document.body.append(link);
      link.click();
      link.remove();
      setTimeout(() => URL.revokeObjectURL(url), 10000);
    } catch (error) {
      window.alert(`The CSV could not be downloaded: ${error.message}`);
    }
  }

  async replay(runId, status) {
    try {
      const reply = await this.app.api.post(`/api/runs/${runId}/replay`);
      status.textContent = `Run ${runId} loaded in the 3D view (${reply.samples} samples).`;
    } catch (error) {
      status.textContent = `Replay refused: ${error.message}`;
    }
  }
}
