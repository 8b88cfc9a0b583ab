// What the page knows: the newest state, the plot buffers, latency, who drives, cues, errors.
// Fed by the connection's messages; read by the DOM modules. No DOM, no socket.

import { Recent, RingTable } from "./ring.js";

/** Plot columns: loop time (s), commands (normalised), roll and pitch (deg). */
export const PLOT_COLUMNS = ["t", "raw_v", "filt_v", "raw_r", "filt_r", "roll", "pitch"];
/** Seconds shown by the plots. */
export const WINDOW_S = 10;
const RAD2DEG = 180 / Math.PI;

export class Model {
  /** @param {{capacity?: number}} opts capacity: plot rows kept (600 = 12 s at 50 Hz) */
  constructor({capacity = 600} = {}) {
    this.table = new RingTable(capacity, PLOT_COLUMNS);
    this.clientId = null;
    this.server = null; // welcome.server: {version, viser_port, backend, state_hz, watchdog_ms}
    this.state = null; // newest state message
    this.latency = new Recent(50);
    this.lastLatencyMs = NaN;
    this.cue = null;
    this.lastDriverEvent = null;
    this.lastError = null;
    this.counts = {welcome: 0, state: 0, error: 0, driver: 0, cue: 0, other: 0};
    this.listeners = {welcome: [], state: [], error: [], driver: [], cue: []};
    this.row = new Array(PLOT_COLUMNS.length).fill(0);
  }

  /** Listen to one kind of message: fn(msg, model). */
  on(kind, fn) {
    this.listeners[kind].push(fn);
  }

  /** Take one server message (already parsed). Unknown or malformed ones are counted, not thrown. */
  handle(msg) {
    if (!msg || typeof msg !== "object") return;
    switch (msg.type) {
      case "welcome":
        this.clientId = msg.client_id ?? null;
        this.server = msg.server ?? null;
        this.table.clear();
        for (const s of msg.history ?? []) this._pushState(s);
        if (msg.history?.length) this.state = msg.history[msg.history.length - 1];
        break;
      case "state":
        if (!msg.raw || !msg.filtered || !msg.robot) { this.counts.other += 1; return; }
        this._pushState(msg);
        this.state = msg;
        if (msg.echo && typeof msg.echo.client_time === "number") {
          const ms = performance.now() - msg.echo.client_time;
          if (ms >= 0 && ms < 60000) { this.lastLatencyMs = ms; this.latency.push(ms); }
        }
        break;
      case "cue":
        this.cue = msg;
        break;
      case "driver":
        this.lastDriverEvent = msg;
        break;
      case "error":
        this.lastError = msg;
        break;
      default:
        this.counts.other += 1;
        return;
    }
    this.counts[msg.type] += 1;
    for (const fn of this.listeners[msg.type]) fn(msg, this);
  }

  _pushState(s) {
    const t = s.t;
    if (typeof t !== "number") return;
    const last = this.table.last("t");
    if (Number.isFinite(last)) {
      if (t <= last && t > last - 1) return; // a state seen already (history, then live)
      if (t < last) this.table.clear(); // loop time went back: the server restarted
    }
    const row = this.row;
    row[0] = t;
    row[1] = s.raw.v; row[2] = s.filtered.v;
    row[3] = s.raw.r; row[4] = s.filtered.r;
    row[5] = s.robot.roll * RAD2DEG; row[6] = s.robot.pitch * RAD2DEG;
    this.table.push(row);
  }

  /** This page's role ("driver" / "viewer"), from the state or from who drives. */
  get role() {
    const s = this.state;
    if (!s) return null;
    if (s.role) return s.role;
    return s.driver && s.driver === this.clientId ? "driver" : "viewer";
  }

  get isDriver() {
    return this.role === "driver";
  }

  /** Median round-trip latency (ms) of the last 50 echoes, or NaN. */
  get latencyMs() {
    return this.latency.median();
  }
}
