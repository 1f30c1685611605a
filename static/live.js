// The live panel: frames go into the ring buffer as they arrive (cheap: a few comparisons per
// channel); the readouts and strip charts are redrawn from the page's animation-frame loop
// (main.js), only when something new came in.

import { CHANNEL, CHANNELS, PHASE_CODE, axisIndex, chartFigure, chartSpecs, frameValues } from "./charts.js";
import { $, fixed, h, setData, setText } from "./dom.js";
import { gLevel, magnitudeLevel, rangeLevel } from "./limits.js";
import { EnvelopeRing } from "./ring.js";

const HISTORY_S = 64;
const BUCKET_S = 0.1;

export class LivePanel {
  constructor(machine, limits) {
    this.machine = machine;
    this.limits = limits;
    this.axes = axisIndex(machine);
    this.period = machine.interpolation_period_s;
    this.ring = new EnvelopeRing({
      channels: CHANNELS,
      bucketS: BUCKET_S,
      capacity: Math.ceil(HISTORY_S / BUCKET_S) + 2,
    });
    this.values = new Float64Array(CHANNELS);
    const points = 2 * this.ring.capacity;
    this.xs = new Float64Array(points);
    this.ys = Array.from({ length: CHANNELS }, () => new Float64Array(points));
    this.phases = new Uint8Array(points);
    this.latest = null;
    this.dirty = false;
    this.planPeak = null;
    this.windowS = Number($("#window-s").value);
    $("#window-s").addEventListener("change", (event) => {
      this.windowS = Number(event.target.value);
      this.dirty = true;
    });

    const container = $("#live-charts");
    container.replaceChildren();
    this.charts = chartSpecs(machine, limits, "live").map((spec) => {
      const chart = chartFigure(spec, { values: true, height: null });
      container.append(chart.figure);
      chart.ys = spec.traces.map((trace) => this.ys[trace.channel]);
      // Frames skipped or lost: a gap, not a straight line (merged groups span up to 1 s).
      chart.plot.maxGap = 1.5;
      return chart;
    });
    this.readouts = this.buildReadouts();
    this.gActual = $("#g-actual");
    this.gCmd = $("#g-cmd");
  }

  buildReadouts() {
    const grid = $("#readout-grid");
    grid.replaceChildren();
    const limits = this.limits;
    const angle = (name) => (v) => rangeLevel(v, limits.axes[name] || {});
    const rows = [
      ["Gx", CHANNEL.gx, "G", 2, () => "ok"],
      ["Gy", CHANNEL.gy, "G", 2, () => "ok"],
      ["Gz", CHANNEL.gz, "G", 2, () => "ok"],
      ["Arm", CHANNEL.armRpm, "rpm", 1, (v) => magnitudeLevel(v, limits.armMaxRpm)],
      ["Roll", CHANNEL.roll, "deg", 1, angle("roll")],
      ["Pitch", CHANNEL.pitch, "deg", 1, angle("pitch")],
    ];
    if (this.axes.yaw !== undefined) rows.push(["Yaw", CHANNEL.yaw, "deg", 1, angle("yaw")]);
    return rows.map(([label, channel, unit, digits, level]) => {
      const out = h("output", { "data-level": "ok", "aria-label": `${label} (${unit})` }, "–");
      grid.append(h("div", { class: "readout" }, h("span", { class: "label" }, `${label} [${unit}]`), out));
      return { out, channel, digits, level };
    });
  }

  // Highest G of the plan being flown (null: none known); G above it is an alarm.
  setPlanPeak(peak) {
    this.planPeak = peak;
  }

  ingest(frames) {
    const values = this.values;
    for (const frame of frames) {
      frameValues(frame, this.axes, values);
      this.ring.push(frame.seq * this.period, values, PHASE_CODE[frame.phase] || 0);
    }
    this.latest = frames[frames.length - 1];
    this.dirty = true;
  }

  // A frame from GET /api/run (while the WebSocket is down): readouts only.
  showFrame(frame) {
    this.latest = frame;
    this.dirty = true;
  }

  render() {
    if (!this.dirty || this.latest === null) return;
    this.dirty = false;
    this.renderReadouts(this.latest);
    this.renderCharts();
  }

  renderReadouts(frame) {
    const running = frame.state === "running";
    const level = gLevel(frame.g, frame.g_cmd, this.limits, running ? this.planPeak : null);
    setText(this.gActual, fixed(frame.g, 2));
    setData(this.gActual, "level", level);
    setText(this.gCmd, fixed(frame.g_cmd, 2));
    setData(this.gCmd, "level", frame.g_cmd === null ? "ok" : rangeLevel(frame.g_cmd, { max: this.limits.maxG }));
    frameValues(frame, this.axes, this.values);
    for (const r of this.readouts) {
      const v = this.values[r.channel];
      setText(r.out, fixed(v, r.digits));
      setData(r.out, "level", r.level(v));
    }
  }

  renderCharts() {
    const ring = this.ring;
    if (ring.count === 0) return;
    const now = ring.lastTime;
    // About one pair of extremes per pixel column: more points only cost drawing time.
    const columns = Math.max(50, this.charts[0].figure.clientWidth - 60);
    const merge = Math.max(1, Math.ceil(this.windowS / BUCKET_S / columns));
    const n = ring.window(now - this.windowS, this.xs, this.ys, this.phases, merge);
    for (let i = 0; i < n; i++) this.xs[i] -= now;
    const values = this.values;
    for (const chart of this.charts) {
      chart.plot.draw({
        xs: this.xs,
        ys: chart.ys,
        n,
        x0: -this.windowS,
        x1: 0,
        phases: chart.spec.phases ? this.phases : null,
        xLabel: (x) => `${Math.round(x)} s`,
      });
      chart.spec.traces.forEach((trace, t) => {
        setText(chart.values[t], fixed(values[trace.channel], 2));
      });
    }
  }
}
