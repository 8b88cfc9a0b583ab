// The Models panel: the filter model versions with their cards, activate, roll back.
// Touches the DOM; talks REST through `api`.

import { $, el, fmtLoss, say, setText } from "../dom.js";

import { suiteText } from "./train.js";

/** One line from a version's short card (GET /api/models): source, date, parent, MSE, suite. */
export function cardSummary(m) {
  if (!m || typeof m !== "object") return "";
  const parts = [];
  if (m.label) parts.push(m.label);
  if (m.source) parts.push(m.source);
  if (m.created) parts.push(String(m.created).replace("T", " ").slice(0, 16));
  if (m.parent) parts.push(`from ${m.parent}`);
  if (m.epochs_run != null) parts.push(`${m.epochs_run} epochs`);
  if (Array.isArray(m.pairs)) parts.push(`${m.pairs.length} pairs`);
  const mse = m.val_mse;
  if (mse && typeof mse === "object" && mse.new != null) {
    parts.push(`val MSE ${fmtLoss(mse.new)} (parent ${fmtLoss(mse.active)})`);
  } else if (typeof mse === "number") {
    parts.push(`val MSE ${fmtLoss(mse)}`);
  }
  if (m.tiny_suite) parts.push(`tiny suite: ${suiteText(m.tiny_suite)}`);
  if (m.read_only) parts.push("read-only");
  return parts.join(" · ");
}

export class ModelsPanel {
  /** @param {{api: import("../api.js").Api}} deps */
  constructor({api}) {
    this.api = api;
    this.e = {};
    for (const id of ["models-refresh", "models-active", "models-list", "models-msg"]) {
      this.e[id] = $(id);
    }
    this.versions = [];
    this.active = null;
    this.e["models-refresh"].addEventListener("click", () => this.refresh());
  }

  msg(text, isError = false) { say(this.e["models-msg"], text, isError); }

  async refresh() {
    try {
      const data = await this.api.get("/api/models");
      this.active = data?.active ?? null;
      this.versions = Array.isArray(data?.versions) ? data.versions : [];
      this.render();
    } catch (err) {
      this.msg(`Could not list models: ${err.detail ?? err.message}`, true);
    }
  }

  render() {
    setText(this.e["models-active"], this.active ?? "–");
    const activeIdx = this.versions.findIndex((m) => m.active || m.version === this.active);
    this.e["models-list"].replaceChildren(...this.versions.map((m, i) => {
      const isActive = m.active || m.version === this.active;
      const label = isActive ? "Active" : activeIdx >= 0 && i < activeIdx ? "Roll back"
        : "Activate";
      const btn = el("button", {type: "button", disabled: isActive,
        onclick: () => this.activate(m.version)}, label);
      const pre = el("pre", {}, "");
      const details = el("details", {}, el("summary", {}, "card"), pre);
      details.addEventListener("toggle", () => {
        if (details.open && !pre.textContent) this.loadCard(m.version, pre);
      });
      return el("li", {"data-version": m.version, class: isActive ? "active" : ""},
        el("span", {class: "name"}, m.version), el("span", {class: "meta"}, cardSummary(m)),
        el("span", {class: "actions"}, btn), details);
    }));
  }

  /** The full card (GET /api/models/{version}) into `pre`. */
  async loadCard(version, pre) {
    try {
      const card = await this.api.get(`/api/models/${encodeURIComponent(version)}`);
      pre.textContent = JSON.stringify(card, null, 1);
    } catch (err) {
      pre.textContent = `could not load the card: ${err.detail ?? err.message}`;
    }
  }

  async activate(version) {
    try {
      await this.api.post(`/api/models/${encodeURIComponent(version)}/activate`);
      this.msg(`Activated ${version}.`);
      await this.refresh();
    } catch (err) {
      this.msg(`Could not activate ${version}: ${err.detail ?? err.message}`, true);
    }
  }
}
