// The status bar, the banners and the drive card's numbers, from the model, the connection's
// status and the input sender. Touches the DOM only; called once per animation frame.

import { $, fmt, setText, show } from "./dom.js";

export class StatusView {
  constructor() {
    this.e = {};
    for (const id of ["st-conn", "st-latency", "st-loop", "st-role", "st-driver", "st-filter",
      "st-model", "st-rec", "st-rec-time", "st-replay", "st-replay-what", "st-job", "st-job-pct", "bn-estop", "bn-estop-reason",
      "bn-fall", "bn-watchdog", "bn-link", "bn-link-reason", "num-in-v", "num-in-r", "num-raw-v",
      "num-raw-r", "num-filt-v", "num-filt-r", "num-source", "num-speed", "num-yawrate",
      "btn-take", "sel-filter", "drive-hint", "drive-reason", "gamepad-state"]) {
      this.e[id] = $(id);
    }
    this.conn = {state: "connecting", attempt: 0, retryInMs: 0, reconnects: 0, reason: ""};
    this.connSince = performance.now();
  }

  setConnection(status) {
    if (status.state !== this.conn.state) this.connSince = performance.now();
    this.conn = status;
  }

  /** Redraw from the model `m`, the sender's current input `input` and the gamepad text. */
  render(m, input, gamepadText) {
    const e = this.e, s = m.state, c = this.conn;
    const open = c.state === "open";
    e["st-conn"].dataset.state = c.state;
    setText(e["st-conn"], open ? "connected" : c.state === "connecting" ? "connecting…"
      : `disconnected — retry in ${(c.retryInMs / 1000).toFixed(1)} s (attempt ${c.attempt})`);
    setText(e["st-latency"], Number.isFinite(m.latencyMs) ? `${m.latencyMs.toFixed(0)} ms` : "–");
    setText(e["st-loop"], s ? `${fmt(s.loop?.hz, 0)} Hz` : "–");
    const role = m.role;
    setText(e["st-role"], role ? role.toUpperCase() : "–");
    e["st-role"].dataset.role = role ?? "";
    const driver = s?.driver ?? null;
    setText(e["st-driver"], driver === null ? "none" : driver === m.clientId ? "you" : driver);
    setText(e["st-filter"], s?.filter?.mode ?? "–");
    setText(e["st-model"], s?.filter?.model ?? "–");
    if (s?.filter?.mode && document.activeElement !== e["sel-filter"]
        && e["sel-filter"].value !== s.filter.mode) e["sel-filter"].value = s.filter.mode;

    const rec = s?.recording ?? null;
    show(e["st-rec"], !!rec);
    if (rec) setText(e["st-rec-time"], `${fmt(rec.elapsed_s, 1)} s ${rec.role ?? ""}`);
    const rp = s?.replay ?? null;
    show(e["st-replay"], !!rp);
    if (rp) setText(e["st-replay-what"], `${rp.label ?? ""} ${Math.round(100 * (rp.i ?? 0) / (rp.n || 1))} %`);
    const job = s?.job ?? null;
    const running = !!job && (job.state === undefined || job.state === "running");
    show(e["st-job"], running);
    if (running) setText(e["st-job-pct"], `${Math.round(100 * (job.progress ?? 0))} %`);

    // banners
    const safety = s?.safety ?? {};
    show(e["bn-estop"], open && !!safety.estop);
    if (safety.estop) setText(e["bn-estop-reason"], safety.reason || "the robot is held, command zero");
    show(e["bn-fall"], open && !!s?.robot?.fell);
    // the watchdog counts after every input: it matters when it tripped under a held deadman
    show(e["bn-watchdog"], open && !!safety.watchdog && !!safety.deadman && !safety.estop
      && !!driver);
    const linkBad = safety.link && safety.link.ok === false;
    const lost = (!open && performance.now() - this.connSince > 800) || linkBad;
    show(e["bn-link"], !!lost);
    if (lost) {
      setText(e["bn-link-reason"], !open ? `to the server: ${c.reason || "reconnecting"}`
        : `to the robot: ${safety.link.reason ?? "no packets"}`);
    }

    // numbers
    setText(e["num-in-v"], fmt(input.v));
    setText(e["num-in-r"], fmt(input.r));
    setText(e["num-source"], input.source);
    setText(e["num-raw-v"], fmt(s?.raw?.v));
    setText(e["num-raw-r"], fmt(s?.raw?.r));
    setText(e["num-filt-v"], fmt(s?.filtered?.v));
    setText(e["num-filt-r"], fmt(s?.filtered?.r));
    setText(e["num-speed"], fmt(s?.robot?.forward_speed));
    setText(e["num-yawrate"], fmt(s?.robot?.yaw_rate));
    setText(e["gamepad-state"], gamepadText);

    const take = e["btn-take"];
    if (role === "driver") setText(take, "Release control");
    else if (driver) setText(take, "Take over");
    else setText(take, "Take control");
    take.dataset.mode = role === "driver" ? "release" : driver ? "force" : "take";
    e["sel-filter"].disabled = role !== "driver";
    // why the robot does not move although the stick is held (re-arm, e-stop, …)
    // (only while this page holds a deadman: idle, the gate always has a reason)
    setText(e["drive-reason"], role === "driver" && input.deadman && safety.reason
      ? safety.reason : "");
    const hint = role === "driver"
      ? "You drive. Hold the stick, WASD / arrows, or the gamepad's RB. Space = e-stop."
      : "You are watching. Take control to drive. Space = e-stop (anyone).";
    setText(e["drive-hint"], input.deadman && role !== "driver"
      ? "Not sent: you are a viewer. Press “Take control” first." : hint);
  }
}
