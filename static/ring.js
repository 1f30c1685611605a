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

  // The buckets from time `from` on, `merge` at a time (groups aligned to whole multiples of
  // `merge` buckets, so they do not change as the window slides), as two points per group:
  // its two extremes in the order they happened. Written into the caller's arrays (2 x
  // capacity long): x in s, y per channel, phase per point. Returns the number of points.
  window(from, xs, ys, phases, merge = 1) {
    let n = 0;
    const first = Math.floor(from / this.bucketS);
    let k = this.count - 1;
    while (k >= 0 && this.bucketAt(k) < first) k--;
    while (k >= 0) {
      const group = Math.floor(this.bucketAt(k) / merge);
      const startK = k;
      while (k >= 0 && Math.floor(this.bucketAt(k) / merge) === group) k--;
      const members = startK - k;
      const i0 = this.slot(startK);
      const x = this.start[i0];
      xs[n] = x;
      xs[n + 1] = x + (members * this.bucketS) / 2;
      phases[n] = phases[n + 1] = this.phase[this.slot(k + 1)];
      for (let c = 0; c < this.channels; c++) {
        const lo = this.lo[c];
        const hi = this.hi[c];
        const rising = this.rising[c];
        let low = NaN;
        let high = NaN;
        let lowAt = 0;
        let highAt = 0;
        for (let m = 0; m < members; m++) {
          const i = this.slot(startK - m);
          if (Number.isNaN(lo[i])) continue;
          // Position of each extreme in time: 2m for the earlier of the bucket's pair.
          const loPos = rising[i] === 1 ? 2 * m : 2 * m + 1;
          const hiPos = rising[i] === 1 ? 2 * m + 1 : 2 * m;
          if (!(lo[i] >= low)) {
            low = lo[i];
            lowAt = loPos;
          }
          if (!(hi[i] <= high)) {
            high = hi[i];
            highAt = hiPos;
          }
        }
        const lowFirst = lowAt < highAt;
        ys[c][n] = lowFirst ? low : high;
        ys[c][n + 1] = lowFirst ? high : low;
      }
      n += 2;
    }
    return n;
  }

  // The ring slot of the k-th newest bucket (k = 0: the newest) and its bucket number.
  slot(k) {
    return (this.head - k + this.capacity) % this.capacity;
  }

  bucketAt(k) {
    return Math.round(this.start[this.slot(k)] / this.bucketS);
  }
}
