// A small canvas chart: lines over time with a grid, y autoscaling, dashed limit lines, the
// parts of a trace beyond a limit drawn again in the alarm colour (as the readouts colour them,
// limits.js), red marks at given times, and an optional phase strip along the bottom.

const MARGIN = { left: 46, right: 8, top: 8, bottom: 18 };
const FONT = "11px system-ui, sans-serif";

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
  // traces: [{color, width = 1.5, dash = []}]; minSpan: the y range at least; include: values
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
    this.observer = new ResizeObserver(() => {
      if (this.last) this.draw(this.last);
    });
    this.observer.observe(canvas);
  }

  setLimits(limits) {
    this.limits = limits;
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
    ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
    const w = width / ratio;
    const hgt = height / ratio;
    ctx.fillStyle = p.background;
    ctx.fillRect(0, 0, w, hgt);
    const plotW = w - MARGIN.left - MARGIN.right;
    const plotH = hgt - MARGIN.top - MARGIN.bottom;
    if (plotW < 10 || plotH < 10 || !(x1 > x0)) return;

    const [y0, y1] = this.yRange(xs, ys, n, x0, x1);
    const px = (x) => MARGIN.left + ((x - x0) / (x1 - x0)) * plotW;
    const py = (y) => MARGIN.top + (1 - (y - y0) / (y1 - y0)) * plotH;
    this.grid(ctx, p, { x0, x1, y0, y1, px, py, plotW, plotH, xLabel });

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
    const span = hi - lo;
    if (span < this.minSpan) {
      const mid = (hi + lo) / 2;
      lo = mid - this.minSpan / 2;
      hi = mid + this.minSpan / 2;
    } else {
      lo -= span * 0.05;
      hi += span * 0.05;
    }
    return [lo, hi];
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
    ctx.lineWidth = trace.width || 1.5;
    ctx.setLineDash(trace.dash || []);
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
    ctx.setLineDash([]);
  }

  phaseStrip(ctx, p, xs, phases, n, px, plotH) {
    const top = MARGIN.top + plotH - 4;
    for (let i = 0; i + 1 < n; i++) {
      const colour = p.phases[phases[i]];
      if (!colour) continue;
      ctx.fillStyle = colour;
      ctx.fillRect(px(xs[i]), top, Math.max(1, px(xs[i + 1]) - px(xs[i])), 4);
    }
  }
}
