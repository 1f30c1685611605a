// The profile library: built-in and uploaded profiles, details, upload with located errors,
// delete, and the plan preview with the pre-flight report (POST /api/profiles/{id}/plan).

import { chartSpecs, clearSeries, drawSeries } from "./charts.js";
import { $, clock, fixed, h, replace } from "./dom.js";
import { csvIssueView, jsonIssueView } from "./issues.js";

// Which preview chart shows a violation of a quantity on an axis.
function chartOf(violation) {
  if (violation.axis === "arm") return "arm";
  if (violation.axis) return "angles";
  return "g";
}

function shareCell(share) {
  const level = share > 1 ? "alarm" : share > 0.9 ? "warn" : "ok";
  return h("td", { "data-level": level }, `${(share * 100).toFixed(0)} %`);
}

export class ProfileLibrary {
  constructor(app) {
    this.app = app;
    this.entries = [];
    this.list = $("#profile-list");
    this.details = $("#profile-details");
    this.upload = $("#profile-upload");
    this.uploadErrors = $("#upload-errors");
    this.status = $("#preview-status");
    this.charts = $("#preview-charts");
    this.report = $("#preflight");
    this.request = 0; // the latest selection; answers to older ones are dropped
    this.upload.addEventListener("change", () => {
      const file = this.upload.files[0];
      if (file) this.uploadFile(file);
    });
  }

  async refresh() {
    this.entries = await this.app.api.get("/api/profiles");
    this.renderList();
  }

  // A profile's name for the run list (a deleted profile keeps its id there).
  nameOf(profileId) {
    const entry = this.entries.find((e) => e.id === profileId);
    return entry ? entry.name : profileId;
  }

  renderList() {
    const selected = this.app.selection.profileId;
    const kind = this.app.machine.kind;
    replace(
      this.list,
      this.entries.map((entry) => {
        const other = entry.machine !== null && entry.machine !== kind;
        return h(
          "li",
          { dataset: { profile: entry.id } },
          h(
            "button",
            {
              type: "button",
              class: "profile-item",
              "aria-pressed": entry.id === selected ? "true" : "false",
              onclick: () => this.select(entry.id),
            },
            h("span", { class: "profile-name" }, entry.name),
            h(
              "span",
              { class: "profile-figures" },
              `${fixed(entry.peak_g, 1)} G · ${clock(entry.duration_s)}`,
              entry.builtin ? h("span", { class: "tag" }, "built-in") : h("span", { class: "tag uploaded" }, entry.kind),
              other ? h("span", { class: "tag warn" }, `for ${entry.machine.toUpperCase()}`) : null,
            ),
          ),
        );
      }),
    );
  }

  async select(profileId) {
    const request = ++this.request;
    this.app.setSelection({ profileId, report: null });
    this.renderList();
    replace(this.details, h("p", { class: "muted" }, "Loading…"));
    replace(this.status, "Planning…");
    clearSeries(this.charts);
    this.report.replaceChildren();
    try {
      const detail = await this.app.api.get(`/api/profiles/${encodeURIComponent(profileId)}`);
      if (request !== this.request) return;
      this.renderDetails(detail);
    } catch (error) {
      if (request === this.request) replace(this.details, h("p", { class: "error-text" }, error.message));
      return;
    }
    if (this.app.role !== "instructor") {
      replace(this.status, "The plan preview is for the instructor's console.");
      return;
    }
    try {
      const planned = await this.app.api.post(`/api/profiles/${encodeURIComponent(profileId)}/plan`);
      if (request !== this.request) return;
      this.renderPlan(planned);
      this.app.setSelection({ profileId, report: planned.report });
    } catch (error) {
      if (request !== this.request) return;
      replace(
        this.status,
        h("span", { class: "error-text" }, `Cannot be planned on ${this.app.machine.name}: ${error.message}`),
      );
      if (error.issues.length) {
        this.report.replaceChildren(
          h("ul", { class: "issues" }, error.issues.map((i) => h("li", { class: "issue", dataset: { field: i.field } }, `${i.field}: ${i.rule}`))),
        );
      }
    }
  }

  renderDetails(detail) {
    const { summary, profile } = detail;
    const segments = profile.segments.map((s, i) => {
      const text =
        s.type === "ramp"
          ? `ramp to ${s.to_g} G at ${s.rate_g_s} G/s`
          : s.type === "hold"
            ? `hold ${s.duration_s} s`
            : `table of ${s.t_s.length} points over ${s.t_s[s.t_s.length - 1]} s`;
      return h("li", {}, `${i}: ${text}`);
    });
    const instructor = this.app.role === "instructor";
    replace(
      this.details,
      h("h3", {}, summary.name),
      summary.description ? h("p", {}, summary.description) : null,
      h(
        "dl",
        { class: "facts" },
        h("div", {}, h("dt", {}, "Peak G"), h("dd", {}, fixed(summary.peak_g, 2))),
        h("div", {}, h("dt", {}, "Duration"), h("dd", {}, clock(summary.duration_s))),
        h("div", {}, h("dt", {}, "Baseline"), h("dd", {}, `${profile.baseline_g} G`)),
        h("div", {}, h("dt", {}, "Machine"), h("dd", {}, profile.machine ? profile.machine.toUpperCase() : "any")),
        profile.gy || profile.gx ? h("div", {}, h("dt", {}, "Gy / Gx"), h("dd", {}, `${profile.gy} / ${profile.gx} G`)) : null,
        profile.yaw_rate_deg_s ? h("div", {}, h("dt", {}, "Yaw rate"), h("dd", {}, `${profile.yaw_rate_deg_s} deg/s`)) : null,
      ),
      h("ol", { class: "segments", start: 0 }, segments),
      summary.source ? h("p", { class: "muted small" }, `Source: ${summary.source}`) : null,
      instructor && !summary.builtin
        ? h("button", { type: "button", class: "danger", id: "profile-delete", onclick: () => this.remove(summary) }, "Delete this profile")
        : null,
    );
  }

  renderPlan({ report, preview }) {
    const limits = this.app.limits;
    const specs = chartSpecs(this.app.machine, limits, "plan");
    const marks = {};
    for (const v of report.violations) (marks[chartOf(v)] ||= []).push(v.t_s);
    drawSeries(this.charts, preview, specs, { marks });
    const verdict = report.feasible ? "feasible" : "NOT FEASIBLE";
    replace(
      this.status,
      h("strong", { class: report.feasible ? "ok-text" : "error-text", id: "plan-verdict", dataset: { feasible: String(report.feasible) } }, `${report.profile} on ${report.machine}: ${verdict}`),
    );
    const above = Object.entries(report.time_above_g_s).map(([g, s]) => `${g} G: ${s.toFixed(1)} s`).join(", ");
    const corners = report.corners.reduce((m, c) => Math.max(m, c.deviation_g), 0);
    const rows = [
      ["Duration (rest to rest)", `${clock(report.duration_s)} (profile ${clock(report.profile_duration_s)})`],
      ["Peak G", fixed(report.peak_g, 3)],
      ["Time above", above],
      ["Max |G − G cmd|", `${fixed(report.max_g_error, 3)} G at corners, ${report.max_g_error_away_from_corners.toExponential(1)} G elsewhere`],
      ["Corners rounded", `${report.corners.length}, worst ${fixed(corners, 3)} G`],
      ["Peak cross-coupling", `${fixed(report.peak_cross_coupling_deg_s2, 1)} deg/s²`],
      ["Head-to-feet G at peak", `${fixed(report.head_to_feet_g_at_peak, 3)} G`],
      ["Abort anywhere: at rest within", `${fixed(report.abort_to_rest_s, 1)} s`],
    ];
    const axes = h(
      "table",
      { class: "axes" },
      h("thead", {}, h("tr", {}, ["Axis", "Peak vel", "share", "Peak acc", "share", "Peak jerk", "share"].map((t) => h("th", { scope: "col" }, t)))),
      h(
        "tbody",
        {},
        report.axes.map((a) =>
          h(
            "tr",
            {},
            h("th", { scope: "row" }, `${a.axis} [${a.unit}]`),
            h("td", {}, fixed(a.peak_velocity, 2)),
            shareCell(a.velocity_share),
            h("td", {}, fixed(a.peak_acceleration, 1)),
            shareCell(a.acceleration_share),
            h("td", {}, fixed(a.peak_jerk, 1)),
            shareCell(a.jerk_share),
          ),
        ),
      ),
    );
    replace(
      this.report,
      h("dl", { class: "facts report" }, rows.map(([k, v]) => h("div", {}, h("dt", {}, k), h("dd", {}, v)))),
      axes,
      report.violations.length
        ? h(
            "div",
            { class: "violations", role: "alert" },
            h("h4", {}, `${report.violations.length} violation(s)`),
            h("ul", {}, report.violations.map((v) => h("li", { class: "violation" }, v.message))),
          )
        : null,
    );
  }

  async uploadFile(file) {
    this.uploadErrors.replaceChildren(h("p", { class: "muted" }, `Uploading ${file.name}…`));
    const text = await file.text();
    try {
      const created = await this.app.api.upload("/api/profiles", file);
      this.uploadErrors.replaceChildren(h("p", { class: "ok-text" }, `Stored “${created.summary.name}” as ${created.id}.`));
      this.upload.value = "";
      await this.refresh();
      await this.select(created.id);
    } catch (error) {
      this.upload.value = "";
      const isCsv = /\.csv$/i.test(file.name) || (!/\.json$/i.test(file.name) && !text.trimStart().startsWith("{"));
      const located = error.issues.length
        ? isCsv
          ? csvIssueView(text, error.issues)
          : jsonIssueView(text, error.issues)
        : null;
      replace(
        this.uploadErrors,
        h("p", { class: "error-text", role: "alert" }, `${file.name}: ${error.message}`),
        located,
      );
    }
  }

  async remove(summary) {
    if (!window.confirm(`Delete the uploaded profile “${summary.name}”? Runs keep their own copy.`)) return;
    try {
      await this.app.api.delete(`/api/profiles/${encodeURIComponent(summary.id)}`);
    } catch (error) {
      replace(this.details, h("p", { class: "error-text" }, error.message));
      return;
    }
    this.app.setSelection({ profileId: null, report: null });
    this.details.replaceChildren();
    clearSeries(this.charts);
    this.report.replaceChildren();
    replace(this.status, "Select a profile.");
    await this.refresh();
  }
}
