// The Takes panel: the list of takes (replay with a filter, rename, delete, CSV), pairing a
// novice take with an expert take, and the pairs. Touches the DOM; talks REST through `api`.

import { $, el, fmt, say } from "../dom.js";

/** An array from a list answer ([...] or {takes: [...]} / {pairs: [...]} / {items: [...]}). */
export function listOf(data, key) {
  if (Array.isArray(data)) return data;
  if (data && Array.isArray(data[key])) return data[key];
  if (data && Array.isArray(data.items)) return data.items;
  return [];
}

export class TakesPanel {
  /** @param {{api: import("../api.js").Api, onPairsChanged: () => void}} deps */
  constructor({api, onPairsChanged}) {
    this.api = api;
    this.onPairsChanged = onPairsChanged;
    this.e = {};
    for (const id of ["takes-refresh", "takes-replay-filter", "takes-list", "pair-novice",
      "pair-expert", "pair-make", "pairs-list", "takes-msg"]) this.e[id] = $(id);
    this.takes = [];
    this.pairs = [];
    this.e["takes-refresh"].addEventListener("click", () => this.refresh());
    this.e["pair-make"].addEventListener("click", () => this.pair());
  }

  msg(text, isError = false) { say(this.e["takes-msg"], text, isError); }

  async refresh() {
    try {
      const [takes, pairs] = await Promise.all([this.api.get("/api/takes"),
        this.api.get("/api/pairs")]);
      this.takes = listOf(takes, "takes");
      this.pairs = listOf(pairs, "pairs");
      this.renderTakes();
      this.renderPairs();
    } catch (err) {
      this.msg(`Could not list takes: ${err.detail ?? err.message}`, true);
    }
  }

  renderTakes() {
    const list = this.e["takes-list"];
    list.replaceChildren(...this.takes.map((t) => this.takeRow(t)));
    if (!this.takes.length) list.append(el("li", {class: "empty"}, "no takes yet"));
    for (const [selId, role] of [["pair-novice", "novice"], ["pair-expert", "expert"]]) {
      const sel = this.e[selId], keep = sel.value;
      const opts = this.takes.filter((t) => t.role === role)
        .map((t) => el("option", {value: t.id}, `${t.label || t.id} (${t.guided ?? "free"})`));
      sel.replaceChildren(...opts);
      if (opts.some((o) => o.value === keep)) sel.value = keep;
    }
  }

  takeRow(t) {
    const name = el("span", {class: "name"}, t.label || t.id);
    const info = el("span", {class: "meta"},
      `${t.role} · ${t.guided ?? "free"} · ${fmt(t.duration_s, 1)} s`
      + `${t.status && t.status !== "complete" ? ` · ${t.status}` : ""}`
      + `${t.interrupted ? " · interrupted" : ""}`);
    const li = el("li", {"data-take": t.id}, name, info);
    const rename = el("button", {type: "button", onclick: () => this.startRename(li, t)}, "Rename");
    const del = el("button", {type: "button", class: "danger", onclick: () => {
      if (del.dataset.armed) this.remove(t.id);
      else { del.dataset.armed = "1"; del.textContent = "Sure?"; }
    }}, "Delete");
    const replay = el("button", {type: "button", onclick: () => this.replay(t.id)}, "Replay");
    const csv = el("a", {href: this.api.link(`/api/takes/${encodeURIComponent(t.id)}/csv`),
      download: `${t.id}.csv`, class: "button"}, "CSV");
    li.append(el("span", {class: "actions"}, replay, rename, csv, del));
    return li;
  }

  startRename(li, t) {
    const input = el("input", {type: "text", value: t.label ?? "", maxlength: "80",
      "aria-label": "new label"});
    const save = el("button", {type: "button", onclick: async () => {
      try {
        await this.api.patch(`/api/takes/${encodeURIComponent(t.id)}`, {label: input.value.trim()});
        this.msg(`Renamed ${t.id}.`);
        await this.refresh();
      } catch (err) {
        this.msg(`Could not rename: ${err.detail ?? err.message}`, true);
      }
    }}, "Save");
    input.addEventListener("keydown", (ev) => { if (ev.key === "Enter") save.click(); });
    li.replaceChildren(input, save, el("button", {type: "button",
      onclick: () => this.renderTakes()}, "Cancel"));
    input.focus();
  }

  async remove(id) {
    try {
      await this.api.del(`/api/takes/${encodeURIComponent(id)}`);
      this.msg(`Deleted ${id}.`);
      await this.refresh();
    } catch (err) {
      this.msg(`Could not delete: ${err.detail ?? err.message}`, true);
    }
  }

  async replay(id) {
    const filter = this.e["takes-replay-filter"].value;
    try {
      await this.api.post("/api/replay", {take: id, filter});
      this.msg(`Replaying ${id} with the filter ${filter}.`);
    } catch (err) {
      this.msg(`Could not replay: ${err.detail ?? err.message}`, true);
    }
  }

  async pair() {
    const novice = this.e["pair-novice"].value, expert = this.e["pair-expert"].value;
    if (!novice || !expert) { this.msg("Choose a novice take and an expert take.", true); return; }
    try {
      const res = await this.api.post("/api/pairs", {novice, expert, offset_s: null, force: false});
      this.msg(`Paired: ${res?.id ?? "done"}.`);
      await this.refresh();
      this.onPairsChanged();
    } catch (err) {
      this.msg(`Could not pair: ${err.detail ?? err.message}`, true);
    }
  }

  renderPairs() {
    const list = this.e["pairs-list"];
    list.replaceChildren(...this.pairs.map((p) => {
      const csv = el("a", {href: this.api.link(`/api/pairs/${encodeURIComponent(p.id)}/csv`),
        download: `${p.id}.csv`, class: "button"}, "CSV");
      const del = el("button", {type: "button", class: "danger", onclick: async () => {
        try {
          await this.api.del(`/api/pairs/${encodeURIComponent(p.id)}`);
          await this.refresh();
          this.onPairsChanged();
        } catch (err) { this.msg(`Could not delete: ${err.detail ?? err.message}`, true); }
      }}, "Delete");
      const o = p.offset_s ?? p.alignment?.offset_s;
      const off = typeof o === "number" ? ` · offset ${fmt(o, 2)} s` : "";
      return el("li", {"data-pair": p.id}, el("span", {class: "name"}, p.id),
        el("span", {class: "meta"},
          `${p.manoeuvre ?? ""} · ${p.novice ?? "?"} → ${p.expert ?? "?"}${off}`),
        el("span", {class: "actions"}, csv, del));
    }));
    if (!this.pairs.length) list.append(el("li", {class: "empty"}, "no pairs yet"));
  }
}
