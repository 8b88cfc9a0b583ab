// The virtual joystick (nipplejs): mouse, pen and touch. Holding it is the deadman.
// Touches the DOM only. read() -> {v, r, deadman}: v = up (forward +), r = right (turns right +).
//
// nipplejs fires "move" only when the thumb moves; read() returns the last position, so the
// sender keeps streaming at its own rate under a still thumb (the watchdog never trips then).

import nipplejs from "/vendor/nipplejs.js";

export class Joystick {
  /** @param {HTMLElement} zone the stick's area (position: relative) @param {number} [size] px */
  constructor(zone, size) {
    size = size ?? (Math.round(0.62 * Math.min(zone.clientWidth, zone.clientHeight)) || 140);
    this.zone = zone;
    this.v = 0;
    this.r = 0;
    this.held = false;
    this.manager = nipplejs.create({
      zone, mode: "static", position: {left: "50%", top: "50%"}, size,
      color: {front: "#4aa3ff", back: "rgba(74, 163, 255, 0.12)"}, restJoystick: true, restOpacity: 0.6, multitouch: false,
    });
    this.manager.on("start", () => { this.held = true; });
    this.manager.on("move", (evt, data) => {
      const vec = (data ?? evt?.data)?.vector; // nipplejs 1.x: evt.data; 0.x: a second argument
      if (!vec) return;
      let x = Number(vec.x) || 0, y = Number(vec.y) || 0;
      const m = Math.hypot(x, y);
      if (m > 1) { x /= m; y /= m; }
      this.r = x;
      this.v = y;
      this.held = true;
    });
    this.manager.on("end", () => this.release());
  }

  /** {v, r, deadman}: the stick's position while held, zeros when released. */
  read() {
    return this.held ? {v: this.v, r: this.r, deadman: true} : {v: 0, r: 0, deadman: false};
  }

  /** Let go (pointer released, the tab hidden, the window blurred). */
  release() {
    this.held = false;
    this.v = 0;
    this.r = 0;
  }
}
