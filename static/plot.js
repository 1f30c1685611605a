// A small canvas chart: lines over time with a grid, y autoscaling, dashed limit lines, the
// parts of a trace beyond a limit drawn again in the alarm colour (as the readouts colour them,
// limits.js), red marks at given times, and an optional phase strip along the bottom.

const MARGIN = { left: 46, right: 8, top: 8, bottom: 18 };
const FONT = "11px system-ui, sans-serif";
const INSET = 3;

let palette = null;

function colours() {
  if (palette === null) {
    const css = getComputedStyle(document.documentElement);
    const get = (name, fallback) => css.getPropertyValue(name).trim() || fallback;
    palette = {
      background: get("--plot-bg", "#10161c"),
      grid: get("--plot-grid", "#27313b"),
      text: get("--muted", "#8b98a5"),
      alarm: get("--alarm", "#ff4d4d"),
      phases: {
        1: get("--phase-spinup", "#5c6bc0"),
        2: get("--phase-profile", "#43a047"),
        3: get("--phase-hold", "#fdd835"),
        4: get("--phase-abort", "#ff4d4d"),
        5: get("--phase-estop", "#ff4d4d"),
        6: get("--phase-spindown", "#8e99a8"),
      },
    };
  }
  return palette;
}

// Round step (1, 2 or 5 x 10^k) for about `count` intervals over `span`.
export function niceStep(span, count) {
  const raw = span / Math.max(1, count);
  const power = 10 ** Math.floor(Math.log10(raw));
  const unit = raw / power;
  return (unit <= 1 ? 1 : unit <= 2 ? 2 : unit <= 5 ? 5 : 10) * power;
}

export class Plot {
  // traces: [{color, width = 1}]; minSpan: the y range at least; include: values
  // the y range always holds (e.g. 0); limits: [{value, side: "above" | "below", trace}] (trace:
  // the one trace it bounds, else all); maxGap: x distance beyond which a line is broken.
  // Values are numbers, NaN where there is none (a gap).
  constructor(canvas, { traces, minSpan = 1, include = [], limits = [], maxGap = Infinity }) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.traces = traces;
    this.minSpan = minSpan;
    this.include = include;
    this.limits = limits;
    this.maxGap = maxGap;
    this.last = null;
    this.layer = null;
    this.gridKey = "";
    this.observer = new ResizeObserver(() => {
      if (this.last) this.draw(this.last);
    });
    this.observer.observe(canvas);
  }

  // The chart is gone (its figure replaced): stop watching its size.
  dispose() {
    this.observer.disconnect();
    this.last = null;
  }

  // xs, ys[trace]: arrays of n points; [x0, x1] the time range shown; marks: times to flag in
  // red; phases: per-point phase codes for the strip; xLabel(x) the tick text.
  draw(args) {
    this.last = args;
    const { xs, ys, n, x0, x1, marks = [], phases = null, xLabel = (x) => x.toFixed(0) } = args;
    const { canvas, ctx } = this;
    const ratio = window.devicePixelRatio || 1;
    const width = Math.max(1, Math.round(canvas.clientWidth * ratio));
    const height = Math.max(1, Math.round(canvas.clientHeight * ratio));
    if (canvas.width !== width || canvas.height !== height) {
      canvas.width = width;
      canvas.height = height;
    }
    const p = colours();
    const w = width / ratio;
    const hgt = height / ratio;
    const plotW = w - MARGIN.left - MARGIN.right;
    const plotH = hgt - MARGIN.top - MARGIN.bottom;
    if (plotW < 10 || plotH < 10 || !(x1 > x0)) {
      ctx.setTransform(1, 0, 0, 1, 0, 0);
      ctx.fillStyle = p.background;
      ctx.fillRect(0, 0, width, height);
      return;
    }

    const [y0, y1] = this.yRange(xs, ys, n, x0, x1);
    const px = (x) => MARGIN.left + ((x - x0) / (x1 - x0)) * plotW;
    // A trace along the range's edge stays in sight: INSET px inside the plot area.
    const py = (y) => MARGIN.top + INSET + (1 - (y - y0) / (y1 - y0)) * (plotH - 2 * INSET);
    // The background, grid and labels change only with the ranges and the size: drawn once
    // into a layer that is then copied (text and grid lines are most of a redraw's cost).
    const key = `${width}x${height}@${ratio}:${x0}:${x1}:${y0}:${y1}`;
    if (key !== this.gridKey) {
      this.gridKey = key;
      this.layer ||= document.createElement("canvas");
      this.layer.width = width;
      this.layer.height = height;
      const layer = this.layer.getContext("2d");
      layer.setTransform(ratio, 0, 0, ratio, 0, 0);
      layer.fillStyle = p.background;
      layer.fillRect(0, 0, w, hgt);
      this.grid(layer, p, { x0, x1, y0, y1, px, py, plotW, plotH, xLabel });
    }
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.drawImage(this.layer, 0, 0);
    ctx.setTransform(ratio, 0, 0, ratio, 0, 0);

    ctx.save();
    ctx.beginPath();
    ctx.rect(MARGIN.left, MARGIN.top, plotW, plotH);
    ctx.clip();
    if (phases) this.phaseStrip(ctx, p, xs, phases, n, px, plotH);
    for (let t = 0; t < this.traces.length; t++) {
      this.line(ctx, this.traces[t], xs, ys[t], n, x0, x1, px, py);
    }
    for (const limit of this.limits) {
      if (limit.value === null || limit.value < y0 || limit.value > y1) continue;
      const y = py(limit.value);
      ctx.strokeStyle = p.alarm;
      ctx.lineWidth = 1;
      ctx.setLineDash([4, 4]);
      ctx.beginPath();
      ctx.moveTo(MARGIN.left, y);
      ctx.lineTo(MARGIN.left + plotW, y);
      ctx.stroke();
      ctx.setLineDash([]);
      // What lies beyond the limit again, in the alarm colour.
      ctx.save();
      ctx.beginPath();
      if (limit.side === "below") ctx.rect(MARGIN.left, y, plotW, MARGIN.top + plotH - y);
      else ctx.rect(MARGIN.left, MARGIN.top, plotW, y - MARGIN.top);
      ctx.clip();
      for (let t = 0; t < this.traces.length; t++) {
        if (limit.trace !== undefined && limit.trace !== t) continue;
        this.line(ctx, { ...this.traces[t], color: p.alarm }, xs, ys[t], n, x0, x1, px, py);
      }
      ctx.restore();
    }
    ctx.strokeStyle = p.alarm;
    ctx.lineWidth = 2;
    for (const x of marks) {
      if (x < x0 || x > x1) continue;
      ctx.beginPath();
      ctx.moveTo(px(x), MARGIN.top);
      ctx.lineTo(px(x), MARGIN.top + plotH);
      ctx.stroke();
    }
    ctx.restore();
  }

  yRange(xs, ys, n, x0, x1) {
    let lo = Infinity;
    let hi = -Infinity;
    for (const series of ys) {
      for (let i = 0; i < n; i++) {
        const x = xs[i];
        if (x < x0 || x > x1) continue;
        const v = series[i];
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
    }
    for (const v of this.include) {
      lo = Math.min(lo, v);
      hi = Math.max(hi, v);
    }
    if (!Number.isFinite(lo) || !Number.isFinite(hi)) {
      lo = 0;
      hi = this.minSpan;
    }
    if (hi - lo < this.minSpan) {
      const mid = (hi + lo) / 2;
      lo = mid - this.minSpan / 2;
      hi = mid + this.minSpan / 2;
    }
    // Out to whole grid steps: the axes keep still while the data moves inside them.
    const step = niceStep(hi - lo, 5);
    // (A rounding crumb past a grid line, -1e-12 rpm at rest, does not add a whole step.)
    const crumb = 1e-6;
    return [Math.floor(lo / step + crumb) * step, Math.ceil(hi / step - crumb) * step];
  }

  grid(ctx, p, { x0, x1, y0, y1, px, py, plotW, plotH, xLabel }) {
    ctx.font = FONT;
    ctx.lineWidth = 1;
    ctx.strokeStyle = p.grid;
    ctx.fillStyle = p.text;
    ctx.textAlign = "right";
    ctx.textBaseline = "middle";
    const yStep = niceStep(y1 - y0, Math.max(2, Math.floor(plotH / 28)));
    const digits = Math.max(0, -Math.floor(Math.log10(yStep) + 1e-9));
    ctx.beginPath();
    for (let y = Math.ceil(y0 / yStep) * yStep; y <= y1; y += yStep) {
      const yy = Math.round(py(y)) + 0.5;
      ctx.moveTo(MARGIN.left, yy);
      ctx.lineTo(MARGIN.left + plotW, yy);
      ctx.fillText(y.toFixed(digits), MARGIN.left - 4, yy);
    }
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    const xStep = niceStep(x1 - x0, Math.max(2, Math.floor(plotW / 60)));
    for (let x = Math.ceil(x0 / xStep) * xStep; x <= x1; x += xStep) {
      const xx = Math.round(px(x)) + 0.5;
      ctx.moveTo(xx, MARGIN.top);
      ctx.lineTo(xx, MARGIN.top + plotH);
      ctx.fillText(xLabel(x), xx, MARGIN.top + plotH + 3);
    }
    ctx.stroke();
  }

  line(ctx, trace, xs, ys, n, x0, x1, px, py) {
    ctx.strokeStyle = trace.color;
    ctx.lineWidth = trace.width || 1;
    ctx.beginPath();
    let open = false;
    let previousX = -Infinity;
    for (let i = 0; i < n; i++) {
      const x = xs[i];
      const y = ys[i];
      if (x < x0 - this.maxGap || x > x1 + this.maxGap) continue;
      if (Number.isNaN(y) || x - previousX > this.maxGap) open = false;
      previousX = x;
      if (Number.isNaN(y)) continue;
      if (open) ctx.lineTo(px(x), py(y));
      else ctx.moveTo(px(x), py(y));
      open = true;
    }
    ctx.stroke();
  }

  phaseStrip(ctx, p, xs, phases, n, px, plotH) {
    const top = MARGIN.top + plotH - 4;
    let from = 0;
    for (let i = 1; i <= n; i++) {
      if (i < n && phases[i] === phases[from]) continue;
      // One rectangle per run of a phase.
      const colour = p.phases[phases[from]];
      if (colour && i - 1 > from) {
        ctx.fillStyle = colour;
        ctx.fillRect(px(xs[from]), top, Math.max(1, px(xs[i - 1]) - px(xs[from])), 4);
      }
      from = i;
    }
  }

}
