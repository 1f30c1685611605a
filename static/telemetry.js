// The telemetry WebSocket (app/ws.py): hello, then batches of 5 ms frames with run events.
//
// The token travels as the subprotocol "token.<token>" next to "centrifuge-telemetry", never in
// the URL. The link reconnects by itself (0.5 s doubling to 5 s), and stops at a 1008 close (the
// token was refused). Batches that arrive much later than they were sent (the page could not
// keep up) give only their newest frame: drawing stale data would only delay the fresh.

const SUBPROTOCOL = "centrifuge-telemetry";
const POLICY_VIOLATION = 1008;
const STALE_S = 1.5;
const OFFSET_WINDOW_S = 30;

export class TelemetryLink {
  // handlers: onHello(hello), onFrames(frames, {skipped}), onEvents(events),
  // onStatus("connecting" | "open" | "closed" | "refused", detail).
  constructor(token, handlers) {
    this.token = token;
    this.handlers = handlers;
    this.socket = null;
    this.retryMs = 500;
    this.timer = null;
    this.stopped = false;
    this.stats = { frames: 0, dropped: 0, skipped: 0, messages: 0, lagS: 0 };
    // Smallest (receive - sent_at) seen over two windows: the clocks' offset plus the network's
    // least delay. A message's lag is its excess over that; a clock step is forgotten in 60 s.
    this.offsetNow = Infinity;
    this.offsetBefore = Infinity;
    this.offsetSince = 0;
  }

  connect() {
    this.stopped = false;
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const socket = new WebSocket(`${scheme}://${location.host}/ws/telemetry`, [
      SUBPROTOCOL,
      `token.${this.token}`,
    ]);
    this.socket = socket;
    this.handlers.onStatus("connecting");
    socket.onmessage = (event) => this.receive(event.data);
    socket.onopen = () => {
      this.retryMs = 500;
      this.handlers.onStatus("open");
    };
    socket.onclose = (event) => {
      if (this.socket !== socket) return;
      this.socket = null;
      if (event.code === POLICY_VIOLATION) {
        this.handlers.onStatus("refused", event.reason);
        return;
      }
      this.handlers.onStatus("closed", event.reason);
      if (!this.stopped) {
        this.timer = setTimeout(() => this.connect(), this.retryMs);
        this.retryMs = Math.min(5000, this.retryMs * 2);
      }
    };
  }

  close() {
    this.stopped = true;
    clearTimeout(this.timer);
    if (this.socket) {
      const socket = this.socket;
      this.socket = null;
      socket.close();
    }
  }

  get open() {
    return this.socket !== null && this.socket.readyState === WebSocket.OPEN;
  }

  send(message) {
    if (!this.open) return false;
    this.socket.send(JSON.stringify(message));
    return true;
  }

  receive(text) {
    let message;
    try {
      message = JSON.parse(text);
    } catch {
      return;
    }
    if (message.type === "hello") {
      this.handlers.onHello(message);
      return;
    }
    if (message.type === "error") {
      console.warn("telemetry:", message.detail);
      return;
    }
    if (message.type !== "frames") return;
    this.stats.messages += 1;
    this.stats.dropped += message.dropped;
    const lag = this.lag(message.sent_at);
    this.stats.lagS = lag;
    if (message.events.length) this.handlers.onEvents(message.events);
    let frames = message.frames;
    let skipped = 0;
    if (lag > STALE_S && frames.length > 1) {
      skipped = frames.length - 1;
      frames = frames.slice(-1);
    }
    this.stats.frames += message.frames.length;
    this.stats.skipped += skipped;
    if (frames.length) this.handlers.onFrames(frames, { skipped });
  }

  lag(sentAt) {
    const now = Date.now() / 1000;
    if (now - this.offsetSince > OFFSET_WINDOW_S) {
      this.offsetBefore = this.offsetNow;
      this.offsetNow = Infinity;
      this.offsetSince = now;
    }
    const offset = now - sentAt;
    this.offsetNow = Math.min(this.offsetNow, offset);
    return Math.max(0, offset - Math.min(this.offsetNow, this.offsetBefore));
  }
}
