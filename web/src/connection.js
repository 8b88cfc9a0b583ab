// The page's WebSocket to the server: JSON frames, reconnect with exponential backoff.
// Touches the socket only, never the DOM.
//
//   const conn = new Connection({url: wsUrl(location, token), onMessage, onStatus});
//   conn.connect();
//   conn.send({type: "control", action: "estop", force: false});

/** @typedef {{state: "connecting"|"open"|"closed", attempt: number, retryInMs: number,
 *   reconnects: number, reason: string}} ConnStatus */

/** The socket's URL for a page at `loc` (same host; `?token=` passed on when given). */
export function wsUrl(loc, token) {
  const proto = loc.protocol === "https:" ? "wss:" : "ws:";
  const q = token ? `?token=${encodeURIComponent(token)}` : "";
  return `${proto}//${loc.host}/ws${q}`;
}

export class Connection {
  /**
   * @param {{url: string, onMessage: (msg: object) => void, onStatus: (s: ConnStatus) => void,
   *   minBackoffMs?: number, maxBackoffMs?: number, staleMs?: number}} opts
   *   staleMs: an open socket silent this long (ms) is closed and reopened (states come at 50 Hz).
   */
  constructor({url, onMessage, onStatus, minBackoffMs = 250, maxBackoffMs = 5000, staleMs = 2500}) {
    this.url = url;
    this.onMessage = onMessage;
    this.onStatus = onStatus;
    this.minBackoffMs = minBackoffMs;
    this.maxBackoffMs = maxBackoffMs;
    this.staleMs = staleMs;
    this.ws = null;
    this.attempt = 0;
    this.reconnects = 0; // opens after the first one
    this.opened = 0;
    this.lastRx = 0;
    this.stopped = false;
    this.retryTimer = null;
    this.retryAt = 0;
    this.reason = "";
    this.watch = setInterval(() => this._checkStale(), 500);
  }

  /** Open the socket (again). */
  connect() {
    if (this.stopped) return;
    clearTimeout(this.retryTimer);
    this.retryTimer = null;
    let ws;
    try {
      ws = new WebSocket(this.url);
    } catch (err) {
      this.reason = String(err);
      this._schedule();
      return;
    }
    this.ws = ws;
    this._status("connecting");
    ws.onopen = () => {
      if (ws !== this.ws) return;
      this.attempt = 0;
      if (this.opened > 0) this.reconnects += 1;
      this.opened += 1;
      this.lastRx = performance.now();
      this.reason = "";
      this._status("open");
    };
    ws.onmessage = (ev) => {
      if (ws !== this.ws) return;
      this.lastRx = performance.now();
      let msg;
      try {
        msg = JSON.parse(ev.data);
      } catch {
        return; // not JSON: ignore the frame, keep the socket
      }
      this.onMessage(msg);
    };
    ws.onclose = (ev) => {
      if (ws !== this.ws) return;
      this.ws = null;
      this.reason = ev.reason || (ev.code === 1006 ? "connection lost" : `closed (${ev.code})`);
      this._schedule();
    };
    ws.onerror = () => { /* onclose follows and schedules the retry */ };
  }

  /** Send one message; false when the socket is not open (the message is dropped, not queued). */
  send(obj) {
    const ws = this.ws;
    if (!ws || ws.readyState !== WebSocket.OPEN) return false;
    ws.send(JSON.stringify(obj));
    return true;
  }

  get isOpen() {
    return !!this.ws && this.ws.readyState === WebSocket.OPEN;
  }

  /** Close for good (no reconnect). */
  stop() {
    this.stopped = true;
    clearTimeout(this.retryTimer);
    clearInterval(this.watch);
    if (this.ws) {
      const ws = this.ws;
      this.ws = null;
      ws.close(1000, "page closed");
    }
    this.reason = "stopped";
    this._status("closed");
  }

  _schedule() {
    if (this.stopped) return;
    const base = Math.min(this.maxBackoffMs, this.minBackoffMs * 2 ** this.attempt);
    const delay = base * (0.75 + 0.5 * Math.random());
    this.attempt += 1;
    this.retryAt = performance.now() + delay;
    this.retryTimer = setTimeout(() => this.connect(), delay);
    this._status("closed");
  }

  _checkStale() {
    if (this.isOpen && performance.now() - this.lastRx > this.staleMs) {
      const ws = this.ws;
      this.ws = null;
      this.reason = `no message for ${(this.staleMs / 1000).toFixed(1)} s`;
      ws.close(4000, "stale");
      this._schedule();
    }
  }

  _status(state) {
    const retryInMs = state === "closed" && this.retryTimer
      ? Math.max(0, this.retryAt - performance.now()) : 0;
    this.onStatus({state, attempt: this.attempt, retryInMs, reconnects: this.reconnects,
      reason: this.reason});
  }
}
