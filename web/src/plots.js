// Live plots (uPlot) over the model's ring buffers: raw vs filtered v, raw vs filtered r, roll
// and pitch, the last 10 s, redrawn on animation frames when new states came in. Touches the DOM
// only. The data handed to uPlot are views into the fixed buffers: nothing grows.

import uPlot from "/vendor/uplot.js";
import { WINDOW_S } from "./model.js";

const RAW = "#f0a030";
const FILT = "#4aa3ff";
const TICKS = [-10, -8, -6, -4, -2, 0];

function timeAxis() {
  return {
    stroke: "#9aa4b2", grid: {stroke: "#2a313c"}, ticks: {stroke: "#2a313c"}, size: 28,
    splits: (u) => TICKS.map((d) => u.scales.x.max + d),
    values: (_u, splits) => splits.map((_s, i) => `${TICKS[i]}`),
  };
}

function valueAxis(label) {
  return {stroke: "#9aa4b2", grid: {stroke: "#2a313c"}, ticks: {stroke: "#2a313c"}, size: 44,
    label, labelSize: 14};
}

/** One time plot: `cols` are model columns (after "t"), drawn against loop time. */
class TimePlot {
  constructor(el, {cols, labels, colors, yLabel, yRange}) {
    this.el = el;
    this.cols = cols;
    const opts = {
      width: Math.max(200, el.clientWidth), height: Math.max(80, el.clientHeight - 26),
      pxAlign: 0, cursor: {show: false}, legend: {show: true, live: false},
      scales: {
        x: {time: false, range: (_u, _min, max) => [max - WINDOW_S, max]},
        y: yRange ? {range: () => yRange}
          : {range: (_u, min, max) => {
            const lo = Math.min(min, -3), hi = Math.max(max, 3);
            return [lo - 0.5, hi + 0.5];
          }},
      },
      axes: [timeAxis(), valueAxis(yLabel)],
      series: [{label: "t (s)"}, ...cols.map((c, i) => ({
        label: labels[i], stroke: colors[i], width: 1.5, points: {show: false},
      }))],
    };
    this.empty = [[], ...cols.map(() => [])];
    this.u = new uPlot(opts, this.empty, el);
    this.ro = new ResizeObserver(() => this.resize());
    this.ro.observe(el);
  }

  resize() {
    const w = Math.max(200, this.el.clientWidth), h = Math.max(80, this.el.clientHeight - 26);
    if (w !== this.u.width || h !== this.u.height) this.u.setSize({width: w, height: h});
  }

  draw(table) {
    if (table.count < 2) { this.u.setData(this.empty); return; }
    this.u.setData([table.column("t"), ...this.cols.map((c) => table.column(c))]);
  }

  /** The data uPlot holds now, copied to plain arrays (for tests). */
  data() {
    const out = {};
    const names = ["t", ...this.cols];
    this.u.data.forEach((arr, i) => { out[names[i]] = Array.from(arr ?? []); });
    return out;
  }
}

/** The dashboard's three plots. */
export class Plots {
  /** @param {{v: HTMLElement, r: HTMLElement, rp: HTMLElement}} els */
  constructor(els) {
    this.v = new TimePlot(els.v, {cols: ["raw_v", "filt_v"], labels: ["raw v", "filtered v"],
      colors: [RAW, FILT], yLabel: "v", yRange: [-1.05, 1.05]});
    this.r = new TimePlot(els.r, {cols: ["raw_r", "filt_r"], labels: ["raw r", "filtered r"],
      colors: [RAW, FILT], yLabel: "r (+ right)", yRange: [-1.05, 1.05]});
    this.rp = new TimePlot(els.rp, {cols: ["roll", "pitch"], labels: ["roll °", "pitch °"],
      colors: ["#e05d7a", "#62d28a"], yLabel: "deg"});
    this.drawn = -1;
    this.draws = 0;
  }

  /** Redraw if the table changed since the last draw; true when it drew. */
  draw(table) {
    if (table.version === this.drawn) return false;
    this.drawn = table.version;
    this.v.draw(table);
    this.r.draw(table);
    this.rp.draw(table);
    this.draws += 1;
    return true;
  }

  data() {
    return {v: this.v.data(), r: this.r.data(), rp: this.rp.data()};
  }
}

/** The training panel's loss curve: epochs against train and validation loss (log scale). */
export class LossPlot {
  constructor(el) {
    this.el = el;
    const opts = {
      width: Math.max(200, el.clientWidth || 300), height: 120, cursor: {show: false},
      legend: {show: true, live: false},
      scales: {x: {time: false}, y: {distr: 3}},
      axes: [{stroke: "#9aa4b2", grid: {stroke: "#2a313c"}, size: 24},
        {stroke: "#9aa4b2", grid: {stroke: "#2a313c"}, size: 50}],
      series: [{label: "epoch"}, {label: "train", stroke: RAW, width: 1.5},
        {label: "val", stroke: FILT, width: 1.5}],
    };
    this.u = new uPlot(opts, [[], [], []], el);
    this.ro = new ResizeObserver(() => {
      const w = Math.max(200, el.clientWidth);
      if (w !== this.u.width) this.u.setSize({width: w, height: 120});
    });
    this.ro.observe(el);
  }

  /** @param {number[]} train @param {number[]} val losses by epoch */
  set(train, val) {
    const n = Math.max(train.length, val.length);
    const x = Array.from({length: n}, (_, i) => i + 1);
    const pos = (a) => x.map((_, i) => (a[i] > 0 ? a[i] : null));
    this.u.setData([x, pos(train), pos(val)]);
  }
}
