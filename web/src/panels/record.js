// The Record panel: role, a guided manoeuvre (or a free take with a label), start / stop, the
// timer, and the guided countdown shown large. Touches the DOM; talks REST through `api`.

import { $, fmt, say, setText, show } from "../dom.js";

const NAMES = {to_max: "To max", halt: "Halt", reversal: "Reversal"};

function describeTarget(t) {
  if (!t) return "";
  const v = t.v > 0.05 ? `forward ${fmt(t.v)}` : t.v < -0.05 ? `back ${fmt(-t.v)}` : "v 0";
  const r = t.r > 0.05 ? `, right ${fmt(t.r)}` : t.r < -0.05 ? `, left ${fmt(-t.r)}` : "";
  return `${v}${r}`;
}

export class RecordPanel {
  /** @param {{api: import("../api.js").Api, model: import("../model.js").Model,
   *   onStopped: () => void}} deps */
  constructor({api, model, onStopped}) {
    this.api = api;
    this.model = model;
    this.onStopped = onStopped;
    this.e = {};
    for (const id of ["rec-role", "rec-guided", "rec-label", "rec-start", "rec-stop", "rec-timer",
      "rec-msg", "cue", "cue-name", "cue-count", "cue-target"]) this.e[id] = $(id);
    this.busy = false;
    this.wasRecording = false;
    this.cueHideAt = 0;
    this.e["rec-start"].addEventListener("click", () => this.start());
    this.e["rec-stop"].addEventListener("click", () => this.stop());
  }

  async start() {
    const guided = this.e["rec-guided"].value || null;
    const body = {role: this.e["rec-role"].value, label: this.e["rec-label"].value.trim(), guided};
    if (!body.label) body.label = guided ? `${guided}` : "free";
    this.busy = true;
    try {
      const res = await this.api.post("/api/takes/start", body);
      say(this.e["rec-msg"], `Recording take ${res?.id ?? ""}${guided ? ": watch the countdown" : ""}.`);
    } catch (err) {
      say(this.e["rec-msg"], `Could not start: ${err.detail ?? err.message}`, true);
    } finally {
      this.busy = false;
    }
  }

  async stop() {
    this.busy = true;
    try {
      const meta = await this.api.post("/api/takes/stop");
      say(this.e["rec-msg"], `Saved take ${meta?.id ?? ""} (${fmt(meta?.duration_s, 1)} s).`);
      this.onStopped();
    } catch (err) {
      say(this.e["rec-msg"], `Could not stop: ${err.detail ?? err.message}`, true);
    } finally {
      this.busy = false;
    }
  }

  /** A cue message: the countdown's phase changed. */
  onCue(cue) {
    setText(this.e["cue-name"], NAMES[cue.manoeuvre] ?? cue.manoeuvre);
    setText(this.e["cue-target"], cue.phase === "cancelled" ? "cancelled"
      : cue.phase === "countdown" && cue.start
        ? `hold ${describeTarget(cue.start)} · at GO: ${describeTarget(cue.target)}`
        : `target: ${describeTarget(cue.target)}`);
    if (cue.phase === "done" || cue.phase === "cancelled") {
      this.cueHideAt = performance.now() + 1500;
      setText(this.e["cue-count"], cue.phase === "done" ? "done" : "✕");
    } else {
      this.cueHideAt = 0;
    }
    show(this.e.cue, true);
    this.e.cue.dataset.phase = cue.phase;
  }

  /** Per frame: the timer, the buttons, the countdown's number. */
  render() {
    const s = this.model.state;
    const rec = s?.recording ?? null;
    const recording = !!rec;
    setText(this.e["rec-timer"], recording ? `${fmt(rec.elapsed_s, 1)} s` : "0.0 s");
    this.e["rec-start"].disabled = recording || this.busy || !this.model.isDriver;
    this.e["rec-stop"].disabled = !recording || this.busy;
    if (this.wasRecording && !recording) this.onStopped(); // also ends of guided takes
    this.wasRecording = recording;

    const cue = this.model.cue;
    if (cue && !this.e.cue.hidden) {
      if (cue.phase === "countdown" && s) {
        const left = Math.max(0, cue.go_t - s.t);
        setText(this.e["cue-count"], left > 0 ? `${Math.ceil(left)}` : "GO");
      } else if (cue.phase === "go") {
        setText(this.e["cue-count"], "GO");
      }
      if (this.cueHideAt && performance.now() > this.cueHideAt) show(this.e.cue, false);
    }
  }
}
