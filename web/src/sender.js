// The input stream: while a deadman is held, one input message every `periodMs` (default 15 ms,
// about 66 Hz: inside the 50–100 Hz the server expects), even when the stick does not move;
// on release (or when the page goes inactive) one last deadman:false input, then silence.
// Talks to the connection only, never the DOM.

const clamp1 = (x) => (Number.isFinite(x) ? Math.max(-1, Math.min(1, x)) : 0);

export class InputSender {
  /**
   * @param {{send: (msg: object) => boolean}} conn
   * @param {Array<{name: string, source: {read: () => {v: number, r: number, deadman: boolean}}}>} sources
   *   in priority order: the first one whose deadman is held drives
   * @param {{periodMs?: number, canDrive?: () => boolean}} opts
   *   canDrive: false while this page is a viewer (its inputs would only be refused)
   */
  constructor(conn, sources, {periodMs = 15, canDrive = () => true} = {}) {
    this.conn = conn;
    this.sources = sources;
    this.periodMs = periodMs;
    this.canDrive = canDrive;
    this.seq = 0;
    this.active = true; // the tab is visible and the window has focus
    this.streaming = false;
    this.current = {v: 0, r: 0, deadman: false, source: "none"};
    this.sent = 0;
    this.lastSendAt = 0;
    this.maxGapMs = 0; // longest gap between two inputs of one held stream (ms)
    this.gaps = new Float64Array(256); // the last 256 gaps while streaming (ms)
    this.nGaps = 0;
    this.timer = setInterval(() => this.tick(), periodMs);
  }

  /** Pick the input: the first source whose deadman is held, else zeros. */
  pick() {
    for (const {name, source} of this.sources) {
      const x = source.read();
      if (x.deadman) return {v: clamp1(x.v), r: clamp1(x.r), deadman: true, source: name};
    }
    return {v: 0, r: 0, deadman: false, source: "none"};
  }

  tick() {
    const x = this.active ? this.pick() : {v: 0, r: 0, deadman: false, source: "none"};
    this.current = x;
    if (x.deadman && this.canDrive()) {
      this.streaming = true;
      this._send(x.v, x.r, true);
    } else if (this.streaming) {
      this.streaming = false;
      this._send(0, 0, false); // one release, then silence
    }
  }

  /** The tab was hidden / the window blurred (false), or came back (true). */
  setActive(active) {
    this.active = active;
    if (!active) this.tick();
  }

  _send(v, r, deadman) {
    this.seq += 1;
    const now = performance.now();
    const ok = this.conn.send({type: "input", seq: this.seq, v, r, deadman, client_time: now});
    if (!ok) return;
    this.sent += 1;
    if (this.lastSendAt && deadman) {
      const gap = now - this.lastSendAt;
      this.gaps[this.nGaps % this.gaps.length] = gap;
      this.nGaps += 1;
      if (gap > this.maxGapMs) this.maxGapMs = gap;
    }
    this.lastSendAt = deadman ? now : 0;
  }

  /** Gaps (ms) between the inputs of held streams: the newest 256, and the longest ever. */
  gapStats() {
    const n = Math.min(this.nGaps, this.gaps.length);
    return {count: this.nGaps, recent: Array.from(this.gaps.subarray(0, n)), max: this.maxGapMs};
  }
}
