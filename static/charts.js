// What the charts show, once for the live view, the plan preview and recorded runs: each chart's
// title, unit, traces and limits. A trace names its live channel (`channel`, index into the
// values made from a frame) and its field in a plan or recorded series (`key`, app/preview.py).

import { h } from "./dom.js";
import { Plot } from "./plot.js";

const COLOUR = {
  command: "#d0d7de",
  g: "#4fc3f7",
  x: "#ff8a65",
  y: "#aed581",
  z: "#4fc3f7",
  roll: "#ce93d8",
  pitch: "#ffd54f",
  yaw: "#4db6ac",
};

// Live channels, in the order `frameValues` fills them.
export const CHANNEL = {
  gCmd: 0, g: 1, gx: 2, gy: 3, gz: 4, armRpm: 5, roll: 6, pitch: 7, yaw: 8,
  wx: 9, wy: 10, wz: 11, cx: 12, cy: 13, cz: 14,
};
export const CHANNELS = 15;

export const PHASE_CODE = { spinup: 1, profile: 2, hold: 3, abort: 4, estop: 5, spindown: 6 };

const DEG = 180 / Math.PI;
const RPM = 60 / (2 * Math.PI);

// The plotted values of a frame (app/telemetry.py Frame) into `out` (NaN where none).
export function frameValues(frame, axes, out) {
  out[CHANNEL.gCmd] = frame.g_cmd === null ? NaN : frame.g_cmd;
  out[CHANNEL.g] = frame.g;
  out[CHANNEL.gx] = frame.gx;
  out[CHANNEL.gy] = frame.gy;
  out[CHANNEL.gz] = frame.gz;
  out[CHANNEL.armRpm] = frame.dq[0] * RPM;
  out[CHANNEL.roll] = frame.q[axes.roll] * DEG;
  out[CHANNEL.pitch] = frame.q[axes.pitch] * DEG;
  out[CHANNEL.yaw] = axes.yaw === undefined ? NaN : frame.q[axes.yaw] * DEG;
  out[CHANNEL.wx] = frame.w[0] * DEG;
  out[CHANNEL.wy] = frame.w[1] * DEG;
  out[CHANNEL.wz] = frame.w[2] * DEG;
  out[CHANNEL.cx] = frame.coupling[0] * DEG;
  out[CHANNEL.cy] = frame.coupling[1] * DEG;
  out[CHANNEL.cz] = frame.coupling[2] * DEG;
  return out;
}

// Joint indices by axis name (joint order follows the paper: CFS arm, roll, pitch; SDT arm,
// yaw, roll, pitch).
export function axisIndex(machine) {
  const index = {};
  machine.axes.forEach((axis, i) => {
    index[axis.name] = i;
  });
  return index;
}

function angleLimits(limits, names) {
  const out = [];
  names.forEach((name, trace) => {
    const axis = limits.axes[name];
    if (!axis) return;
    if (axis.max !== null) out.push({ value: axis.max, side: "above", trace });
    if (axis.min !== null) out.push({ value: axis.min, side: "below", trace });
  });
  return out;
}

// The chart definitions for a machine and a source of data: "live" (frames, which also carry
// the felt rates and cross-coupling), "plan" or "record" (series of app/preview.py).
export function chartSpecs(machine, limits, source) {
  const live = source === "live";
  const hasYaw = machine.axes.some((a) => a.name === "yaw");
  const angles = hasYaw ? ["roll", "pitch", "yaw"] : ["roll", "pitch"];
  const specs = [
    {
      id: "g",
      title: "G: command and actual",
      unit: "G",
      minSpan: 0.5,
      include: [1],
      phases: true,
      limits: [{ value: limits.maxG, side: "above" }],
      traces: [
        { label: source === "plan" ? "planned" : "actual", key: "g", channel: CHANNEL.g, color: COLOUR.g, width: 3 },
        // Drawn thin on top of the actual G: where they agree the command is its white core.
        { label: "command", key: "g_cmd", channel: CHANNEL.gCmd, color: COLOUR.command },
      ],
    },
    {
      id: "gxyz",
      title: "Gx, Gy, Gz (pilot frame)",
      unit: "G",
      minSpan: 0.5,
      include: [0],
      limits: [],
      traces: [
        { label: "Gx", key: "gx", channel: CHANNEL.gx, color: COLOUR.x },
        { label: "Gy", key: "gy", channel: CHANNEL.gy, color: COLOUR.y },
        { label: "Gz", key: "gz", channel: CHANNEL.gz, color: COLOUR.z },
      ],
    },
    {
      id: "arm",
      title: "Arm speed",
      unit: "rpm",
      minSpan: 2,
      include: [0],
      limits: [{ value: limits.armMaxRpm, side: "above" }, { value: -limits.armMaxRpm, side: "below" }],
      traces: [{ label: "arm", key: "arm_rpm", channel: CHANNEL.armRpm, color: COLOUR.g, width: 2 }],
    },
    {
      id: "angles",
      title: "Gondola angles",
      unit: "deg",
      minSpan: 5,
      include: [0],
      limits: angleLimits(limits, angles),
      traces: angles.map((name) => ({
        label: name,
        key: `${name}_deg`,
        channel: CHANNEL[name],
        color: COLOUR[name],
      })),
    },
  ];
  if (live) {
    specs.push(
      {
        id: "rates",
        title: "Felt angular rate",
        unit: "deg/s",
        minSpan: 2,
        include: [0],
        limits: [],
        traces: [
          { label: "ωx", channel: CHANNEL.wx, color: COLOUR.x },
          { label: "ωy", channel: CHANNEL.wy, color: COLOUR.y },
          { label: "ωz", channel: CHANNEL.wz, color: COLOUR.z },
        ],
      },
      {
        id: "coupling",
        title: "Cross-coupling",
        unit: "deg/s²",
        minSpan: 2,
        include: [0],
        limits: [],
        traces: [
          { label: "x", channel: CHANNEL.cx, color: COLOUR.x },
          { label: "y", channel: CHANNEL.cy, color: COLOUR.y },
          { label: "z", channel: CHANNEL.cz, color: COLOUR.z },
        ],
      },
    );
  }
  return specs;
}

// A chart's figure: caption with a legend (latest value per trace when `values`), and the
// canvas (`height` in px, or null: the style sheet's). Returns {figure, plot, values: [output
// per trace], spec}.
export function chartFigure(spec, { values = false, height = 140 } = {}) {
  const outputs = [];
  const legend = spec.traces.map((trace) => {
    const out = values ? h("output", { class: "legend-value" }, "–") : null;
    outputs.push(out);
    return h(
      "span",
      { class: "legend-item" },
      h("span", { class: "swatch", style: `background:${trace.color}` }),
      trace.label,
      out ? " " : null,
      out,
    );
  });
  const canvas = h("canvas", {
    role: "img",
    style: height ? `height:${height}px` : null,
    "aria-label": `${spec.title} (${spec.unit}): ${spec.traces.map((t) => t.label).join(", ")}`,
  });
  const figure = h(
    "figure",
    { class: "chart", dataset: { chart: spec.id } },
    h("figcaption", {}, h("span", { class: "chart-title" }, `${spec.title} [${spec.unit}]`), legend),
    canvas,
  );
  const plot = new Plot(canvas, {
    traces: spec.traces,
    minSpan: spec.minSpan,
    include: spec.include,
    limits: spec.limits,
  });
  return { figure, plot, values: outputs, spec };
}

// Numbers for the plot: null (no value, e.g. g_cmd outside the profile) becomes NaN.
export function numbers(list) {
  const out = new Float64Array(list.length);
  for (let i = 0; i < list.length; i++) out[i] = list[i] === null ? NaN : list[i];
  return out;
}

// Draws a plan or recorded series (app/preview.py Series) into freshly made charts inside
// `container`; marks[chart id] are times to flag in red (violations).
const drawn = new WeakMap();

// Empties a container of series charts.
export function clearSeries(container) {
  for (const chart of drawn.get(container) || []) chart.plot.dispose();
  drawn.delete(container);
  container.replaceChildren();
}

export function drawSeries(container, series, specs, { marks = {}, height = 120 } = {}) {
  clearSeries(container);
  const xs = numbers(series.t);
  const n = xs.length;
  const x0 = n ? xs[0] : 0;
  const x1 = n ? Math.max(xs[n - 1], x0 + 1) : 1;
  const charts = [];
  for (const spec of specs) {
    const chart = chartFigure(spec, { height });
    container.append(chart.figure);
    const ys = spec.traces.map((trace) =>
      series[trace.key] ? numbers(series[trace.key]) : new Float64Array(n).fill(NaN),
    );
    chart.plot.draw({ xs, ys, n, x0, x1, marks: marks[spec.id] || [], xLabel: (x) => `${x.toFixed(0)} s` });
    charts.push(chart);
  }
  drawn.set(container, charts);
  return charts;
}
