// The dashboard's wiring: the model, the connection, the inputs and their sender, the views and
// panels, one animation-frame loop, and a small read-only hook for tests (window.quadteleop).

import { Api } from "./api.js";
import { Connection, wsUrl } from "./connection.js";
import { $, setText, show } from "./dom.js";
import { Gamepad } from "./input/gamepad.js";
import { Joystick } from "./input/joystick.js";
import { Keyboard } from "./input/keyboard.js";
import { Model } from "./model.js";
import { ModelsPanel } from "./panels/models.js";
import { RecordPanel } from "./panels/record.js";
import { TakesPanel } from "./panels/takes.js";
import { TrainPanel } from "./panels/train.js";
import { Plots } from "./plots.js";
import { Recent } from "./ring.js";
import { InputSender } from "./sender.js";
import { StatusView } from "./status.js";
import { setupTabs } from "./tabs.js";
import { ViserView } from "./viser.js";

const params = new URLSearchParams(location.search);
const token = params.get("token");

const model = new Model();
const api = new Api({token, clientId: () => model.clientId});
const status = new StatusView();
const plots = new Plots({v: $("plot-v"), r: $("plot-r"), rp: $("plot-rp")});
const viser = new ViserView($("viser"), $("viser-off"), $("btn-viser"));

const toastEl = $("bn-toast");
let toastUntil = 0;
function toast(text, ms = 4000) {
  setText(toastEl, text);
  show(toastEl, true);
  toastUntil = performance.now() + ms;
}

let conn = null;
const control = (action, force = false) => conn.send({type: "control", action, force});
const estop = () => { control("estop"); toast("E-stop sent."); };

const joystick = new Joystick($("stick"));
const keyboard = new Keyboard(window, {onEstop: estop});
const gamepad = new Gamepad(navigator, {onEstop: estop});

let welcomes = 0;
conn = new Connection({
  url: wsUrl(location, token),
  onMessage: (msg) => model.handle(msg),
  onStatus: (s) => status.setConnection(s),
});
const sender = new InputSender(conn, [
  {name: "joystick", source: joystick},
  {name: "gamepad", source: gamepad},
  {name: "keyboard", source: keyboard},
], {canDrive: () => model.isDriver && !model.state?.safety?.estop});

model.on("welcome", (msg) => {
  welcomes += 1;
  // a welcome after the first one means the socket came back from a drop: viser's client may
  // not have reconnected (it only retries while focused), so load its iframe again
  viser.setPort(msg.server?.viser_port, welcomes > 1);
});
const lastErrorAt = {};
model.on("error", (msg) => {
  const now = performance.now();
  if (now - (lastErrorAt[msg.code] ?? -1e9) < 2000) return; // one toast per kind per 2 s
  lastErrorAt[msg.code] = now;
  toast(`Server: ${msg.message ?? msg.code}`);
});
model.on("driver", (msg) => {
  const who = msg.driver === null ? "nobody" : msg.driver === model.clientId ? "you" : msg.driver;
  toast(`Driver: ${who} (${msg.reason})`, 2500);
});
model.on("cue", (msg) => record.onCue(msg));

// -- the page goes inactive: hidden tab or lost focus -> release everything, one deadman:false
function setActive(active) {
  if (!active) { joystick.release(); keyboard.release(); }
  sender.setActive(active);
}
document.addEventListener("visibilitychange", () => setActive(document.visibilityState === "visible"));
window.addEventListener("blur", () => setActive(false));
window.addEventListener("focus", () => setActive(document.visibilityState === "visible"));
window.addEventListener("pagehide", () => setActive(false));

// -- drive card buttons
$("btn-take").addEventListener("click", (ev) => {
  const mode = ev.currentTarget.dataset.mode;
  if (mode === "release") control("release");
  else control("take", mode === "force");
});
$("btn-estop").addEventListener("click", estop);
$("btn-clear").addEventListener("click", () => control("clear"));
$("btn-reset").addEventListener("click", () => control("reset"));
$("sel-filter").addEventListener("change", (ev) => {
  conn.send({type: "filter", mode: ev.currentTarget.value});
});

// -- panels
const models = new ModelsPanel({api});
const train = new TrainPanel({api, model, onActivated: () => models.refresh()});
const takes = new TakesPanel({api, onPairsChanged: () => train.refreshPairs()});
const record = new RecordPanel({api, model, onStopped: () => { takes.refresh(); train.refreshPairs(); }});
setupTabs({
  "tab-record": null,
  "tab-takes": () => takes.refresh(),
  "tab-train": () => train.refreshPairs(),
  "tab-models": () => models.refresh(),
});

// Esc stops a take (LeRobot's key for it); the Stop button does the same
window.addEventListener("keydown", (ev) => {
  if (ev.key === "Escape" && model.state?.recording) record.stop();
});

// -- one loop per animation frame: plots, status, panels
const frames = new Recent(1200);
let lastFrame = 0;
function frame(now) {
  if (lastFrame) frames.push(now - lastFrame);
  lastFrame = now;
  plots.draw(model.table);
  status.render(model, sender.current, gamepad.describe());
  record.render();
  train.render();
  if (toastUntil && now > toastUntil) { toastUntil = 0; show(toastEl, false); }
  requestAnimationFrame(frame);
}
requestAnimationFrame(frame);
conn.connect();

// -- the test hook: read-only views of what the page holds (plus feed/stop with ?testhook=1)
const hook = {
  state: () => (model.state ? structuredClone(model.state) : null),
  clientId: () => model.clientId,
  role: () => model.role,
  plotData: () => plots.data(),
  latencyMs: () => model.latencyMs,
  connection: () => ({...status.conn}),
  input: () => ({...sender.current}),
  inputGaps: () => sender.gapStats(),
  counts: () => ({...model.counts, inputsSent: sender.sent, draws: plots.draws,
    welcomes, viserLoads: viser.loads}),
  bufferRows: () => model.table.count,
  frameIntervals: () => Array.from(frames.buf.subarray(0, frames.n)),
  viser: () => ({url: viser.url, shown: viser.shown, loads: viser.loads}),
};
if (params.has("testhook")) {
  hook.test = {
    /** Feed one server frame (JSON text) through the same handler as the socket's. */
    feed: (text) => model.handle(JSON.parse(text)),
    /** Close the socket for good (so fed messages are the only ones). */
    stop: () => conn.stop(),
    showViser: (on) => viser.setShown(on),
    /** Pretend the (stopped) socket is open, so that fed states render as if live. */
    connected: (on) => status.setConnection({...status.conn, state: on ? "open" : "closed"}),
  };
}
window.quadteleop = Object.freeze(hook);
