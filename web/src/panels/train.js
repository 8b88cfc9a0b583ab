// The Train panel: pairs (or all) and the synthetic ones, retrain, a progress bar, the live loss
// curve, cancel, the result (new against active validation MSE, the tiny suite) and activate.
// Touches the DOM; talks REST through `api`.

import { $, el, fmt, fmtLoss, say, setText, show } from "../dom.js";
import { LossPlot } from "../plots.js";
import { listOf } from "./takes.js";

const DEG = 180 / Math.PI;

/** The tiny suite's result: {falls, peak_roll_rad, peak_pitch_rad, runs} (issue 14's jobs). */
export function suiteText(suite) {
  if (!suite || typeof suite !== "object") return "–";
  if ("falls" in suite) {
    const n = Array.isArray(suite.runs) ? ` of ${suite.runs.length} runs` : "";
    return `${suite.falls} falls${n} · peak roll ${fmt(suite.peak_roll_rad * DEG, 1)}° · `
      + `peak pitch ${fmt(suite.peak_pitch_rad * DEG, 1)}°`;
  }
  const parts = [];
  for (const [k, v] of Object.entries(suite)) {
    if (v === null || typeof v === "object") continue;
    parts.push(`${k} ${typeof v === "number" ? fmt(v, Math.abs(v) < 10 ? 3 : 1) : v}`);
  }
  return parts.join(" · ") || JSON.stringify(suite).slice(0, 200);
}

export class TrainPanel {
  /** @param {{api: import("../api.js").Api, model: import("../model.js").Model,
   *   onActivated: () => void}} deps */
  constructor({api, model, onActivated}) {
    this.api = api;
    this.model = model;
    this.onActivated = onActivated;
    this.e = {};
    for (const id of ["train-all", "train-synth", "train-pairs", "train-epochs", "train-activate",
      "train-start", "train-cancel", "train-phase", "train-progress", "train-bar", "train-pct",
      "plot-loss", "train-result", "res-version", "res-new", "res-active", "res-suite",
      "train-activate-btn", "train-msg"]) this.e[id] = $(id);
    this.loss = new LossPlot(this.e["plot-loss"]);
    this.job = null; // id of the job we follow
    this.info = null; // the newest GET /api/train/{job}
    this.polling = false;
    this.result = null;
    this.curve = new Map(); // epoch -> [train loss, val loss] of the job followed
    this.e["train-start"].addEventListener("click", () => this.start());
    this.e["train-cancel"].addEventListener("click", () => this.cancel());
    this.e["train-activate-btn"].addEventListener("click", () => this.activate());
    this.e["train-all"].addEventListener("change", () => this.syncPairBoxes());
  }

  msg(text, isError = false) { say(this.e["train-msg"], text, isError); }

  async refreshPairs() {
    try {
      const pairs = listOf(await this.api.get("/api/pairs"), "pairs");
      const ul = this.e["train-pairs"];
      const checked = new Set([...ul.querySelectorAll("input:checked")].map((i) => i.value));
      ul.replaceChildren(...pairs.map((p) => el("li", {}, el("label", {},
        el("input", {type: "checkbox", value: p.id, checked: checked.has(p.id)}), ` ${p.id}`))));
      this.syncPairBoxes();
    } catch (err) {
      this.msg(`Could not list pairs: ${err.detail ?? err.message}`, true);
    }
  }

  syncPairBoxes() {
    const all = this.e["train-all"].checked;
    for (const box of this.e["train-pairs"].querySelectorAll("input")) box.disabled = all;
  }

  async start() {
    const pairs = this.e["train-all"].checked ? "all"
      : [...this.e["train-pairs"].querySelectorAll("input:checked")].map((i) => i.value);
    if (Array.isArray(pairs) && !pairs.length) { this.msg("Choose at least one pair.", true); return; }
    const epochs = parseInt(this.e["train-epochs"].value, 10);
    const body = {pairs, include_synthetic: this.e["train-synth"].checked,
      max_epochs: Number.isFinite(epochs) && epochs > 0 ? epochs : null,
      activate: this.e["train-activate"].value};
    try {
      const res = await this.api.post("/api/train", body);
      this.follow(res.job ?? res.id);
      this.msg(`Training job ${this.job} started.`);
    } catch (err) {
      this.msg(`Could not start training: ${err.detail ?? err.message}`, true);
    }
  }

  follow(jobId) {
    if (!jobId || jobId === this.job) return;
    this.job = jobId;
    this.info = null;
    this.result = null;
    this.curve.clear();
    show(this.e["train-result"], false);
    this.loss.set([], []);
    if (!this.polling) this.poll();
  }

  async poll() {
    this.polling = true;
    while (this.job) {
      const id = this.job;
      try {
        const info = await this.api.get(`/api/train/${encodeURIComponent(id)}`);
        if (id !== this.job) continue;
        this.info = info;
        if (info.losses) this.loss.set(info.losses.train ?? [], info.losses.val ?? []);
        else this.addPoint(info);
        if (info.state && info.state !== "running") {
          this.finish(info);
          break;
        }
      } catch (err) {
        this.msg(`Lost the job ${id}: ${err.detail ?? err.message}`, true);
        if (err.status === 404) { this.job = null; break; }
      }
      await new Promise((res) => setTimeout(res, 700));
    }
    this.polling = false;
  }

  /** One epoch's losses (from the state's job field or a poll) onto the live curve. */
  addPoint(job) {
    const ep = job.epoch;
    if (!Number.isFinite(ep) || ep < 1 || (job.train_loss == null && job.val_loss == null)) return;
    const old = this.curve.get(ep);
    if (old && old[0] === job.train_loss && old[1] === job.val_loss) return;
    this.curve.set(ep, [job.train_loss, job.val_loss]);
    const eps = [...this.curve.keys()].sort((a, b) => a - b);
    const n = eps[eps.length - 1];
    const train = new Array(n).fill(null), val = new Array(n).fill(null);
    for (const k of eps) { [train[k - 1], val[k - 1]] = this.curve.get(k); }
    this.loss.set(train, val);
  }

  finish(info) {
    const state = info.state;
    this.job = null;
    if (state === "done" && info.result) {
      // the version and "activated" are the job's own fields; the result has the figures
      const r = {...info.result, version: info.version ?? info.result.version,
        activated: info.activated ?? info.result.activated};
      this.result = r;
      setText(this.e["res-version"], r.version ?? "–");
      setText(this.e["res-new"], fmtLoss(r.val_mse_new));
      setText(this.e["res-active"], fmtLoss(r.val_mse_active));
      setText(this.e["res-suite"], suiteText(r.tiny_suite));
      this.e["res-new"].classList.toggle("better", r.better === true);
      this.e["train-activate-btn"].disabled = !r.version || !!r.activated;
      setText(this.e["train-activate-btn"], r.activated ? "Activated" : `Activate ${r.version ?? ""}`);
      show(this.e["train-result"], true);
      this.msg(r.activated ? `Trained and activated ${r.version}.` : `Trained ${r.version}.`);
      if (r.activated) this.onActivated();
    } else {
      this.msg(`Training ${state}${info.error ? `: ${info.error}` : ""}.`, state === "failed");
    }
    this.setProgress(state === "done" ? 1 : info.progress ?? 0, state);
  }

  async cancel() {
    const id = this.job ?? this.model.state?.job?.id;
    if (!id) return;
    try {
      await this.api.del(`/api/train/${encodeURIComponent(id)}`);
      this.msg(`Cancelling ${id}…`);
    } catch (err) {
      this.msg(`Could not cancel: ${err.detail ?? err.message}`, true);
    }
  }

  async activate() {
    const version = this.result?.version;
    if (!version) return;
    try {
      await this.api.post(`/api/models/${encodeURIComponent(version)}/activate`);
      this.e["train-activate-btn"].disabled = true;
      setText(this.e["train-activate-btn"], "Activated");
      this.msg(`Activated ${version}.`);
      this.onActivated();
    } catch (err) {
      this.msg(`Could not activate: ${err.detail ?? err.message}`, true);
    }
  }

  setProgress(p, phase) {
    const pct = Math.max(0, Math.min(100, Math.round(100 * (Number(p) || 0))));
    this.e["train-bar"].style.width = `${pct}%`;
    setText(this.e["train-pct"], `${pct} %`);
    this.e["train-progress"].setAttribute("aria-valuenow", String(pct));
    setText(this.e["train-phase"], phase ?? "");
  }

  /** Per frame: the live progress from the state's job field. */
  render() {
    const job = this.model.state?.job ?? null;
    const running = !!job && (job.state === undefined || job.state === "running");
    if (job?.id && running) this.follow(job.id);
    if (running && job.id === this.job) {
      this.addPoint(job);
      const epochs = job.max_epochs ? ` epoch ${job.epoch ?? 0}/${job.max_epochs}` : "";
      const eta = Number.isFinite(job.eta_s) ? ` · ${Math.round(job.eta_s)} s left` : "";
      this.setProgress(job.progress ?? 0, `${job.phase ?? "running"}${epochs}${eta}`);
    }
    this.e["train-cancel"].disabled = !(running || this.job);
    this.e["train-start"].disabled = running || !!this.job;
  }
}
