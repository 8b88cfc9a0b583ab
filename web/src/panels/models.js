// The Models panel: the filter model versions with their cards, activate, roll back.
// Touches the DOM; talks REST through `api`.

import { $, el, say, setText } from "../dom.js";

const CARD_KEYS = ["created", "trained_on", "pairs", "epochs", "val_mse", "parent", "notes"];

function cardSummary(card) {
  if (!card || typeof card !== "object") return "";
  const parts = [];
  for (const k of CARD_KEYS) {
    const v = card[k];
    if (v === undefined || v === null) continue;
    parts.push(`${k}: ${typeof v === "object" ? JSON.stringify(v).slice(0, 60) : v}`);
  }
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
      const details = el("details", {}, el("summary", {}, "card"),
        el("pre", {}, JSON.stringify(m.card ?? {}, null, 1)));
      return el("li", {"data-version": m.version, class: isActive ? "active" : ""},
        el("span", {class: "name"}, m.version), el("span", {class: "meta"}, cardSummary(m.card)),
        el("span", {class: "actions"}, btn), details);
    }));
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
