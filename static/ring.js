// The browser's ring buffer of live telemetry: the last minutes of every plotted channel as
// min/max envelopes over fixed buckets of machine time, so a chart draws about one point pair
// per pixel column whatever the frame rate (200 frames/s at time scale 1, thousands when the
// console runs faster), keeps every peak, and the memory is fixed at construction.

export class EnvelopeRing {
  constructor({ channels, bucketS, capacity }) {
    this.channels = channels;
    this.bucketS = bucketS;
    this.capacity = capacity;
    this.start = new Float64Array(capacity);
    this.phase = new Uint8Array(capacity);
    this.lo = Array.from({ length: channels }, () => new Float32Array(capacity));
    this.hi = Array.from({ length: channels }, () => new Float32Array(capacity));
    // 1 when the bucket's minimum came before its maximum: the pair is drawn in that order.
    this.rising = Array.from({ length: channels }, () => new Uint8Array(capacity));
    this.count = 0;
    this.head = -1;
    this.bucket = NaN;
    this.lastTime = NaN;
  }

  clear() {
    this.count = 0;
    this.head = -1;
    this.bucket = NaN;
    this.lastTime = NaN;
  }

  // One sample at machine time `time` (s); values[c] may be NaN (no value: a gap).
  push(time, values, phase) {
    const bucket = Math.floor(time / this.bucketS);
    if (bucket !== this.bucket) {
      if (bucket < this.bucket) this.clear(); // the console restarted: its clock went back
      this.head = (this.head + 1) % this.capacity;
      this.count = Math.min(this.count + 1, this.capacity);
      this.bucket = bucket;
      this.start[this.head] = bucket * this.bucketS;
      for (let c = 0; c < this.channels; c++) {
        this.lo[c][this.head] = NaN;
        this.hi[c][this.head] = NaN;
        this.rising[c][this.head] = 0;
      }
    }
    const i = this.head;
    this.phase[i] = phase;
    for (let c = 0; c < this.channels; c++) {
      const v = values[c];
      if (Number.isNaN(v)) continue;
      const lo = this.lo[c];
      const hi = this.hi[c];
      if (Number.isNaN(lo[i])) {
        lo[i] = v;
        hi[i] = v;
      } else if (v < lo[i]) {
        lo[i] = v;
        this.rising[c][i] = 0;
      } else if (v > hi[i]) {
        hi[i] = v;
        this.rising[c][i] = 1;
      }
    }
    this.lastTime = time;
  }

  // The buckets from time `from` on, as two points each (first and second extreme in the
  // order they happened), written into the caller's arrays (2 x capacity long): x in s, y per
  // channel, phase per point. Returns the number of points.
  window(from, xs, ys, phases) {
    let n = 0;
    const half = this.bucketS / 2;
    for (let k = this.count - 1; k >= 0; k--) {
      const i = (this.head - k + this.capacity) % this.capacity;
      const x = this.start[i];
      if (x + this.bucketS < from) continue;
      xs[n] = x;
      xs[n + 1] = x + half;
      phases[n] = phases[n + 1] = this.phase[i];
      for (let c = 0; c < this.channels; c++) {
        const firstLo = this.rising[c][i] === 1;
        ys[c][n] = firstLo ? this.lo[c][i] : this.hi[c][i];
        ys[c][n + 1] = firstLo ? this.hi[c][i] : this.lo[c][i];
      }
      n += 2;
    }
    return n;
  }
}
