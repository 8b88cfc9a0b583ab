// A gamepad through the Gamepad API (standard mapping): left stick = v (up +) and r (right +),
// RB / R1 (button 5) = deadman, B / Circle (button 1) = e-stop. Stops when the pad disconnects.
// No DOM, no socket: it polls navigator.getGamepads().

export const DEADMAN_BUTTON = 5; // RB / R1
export const ESTOP_BUTTON = 1; // B / Circle
export const DEADZONE = 0.15; // of the stick's radius

/** A radial deadzone, rescaled so that the output starts at 0 at the zone's edge. */
export function deadzone(x, y, dz = DEADZONE) {
  const m = Math.hypot(x, y);
  if (m < dz) return [0, 0];
  const k = Math.min(1, (m - dz) / (1 - dz)) / m;
  return [x * k, y * k];
}

export class Gamepad {
  /** @param {Navigator} nav @param {{onEstop: () => void}} opts */
  constructor(nav, {onEstop}) {
    this.nav = nav;
    this.onEstop = onEstop;
    this.index = null;
    this.id = null;
    this.estopWas = false;
    if (typeof window !== "undefined") {
      window.addEventListener("gamepadconnected", (e) => {
        if (this.index === null) { this.index = e.gamepad.index; this.id = e.gamepad.id; }
      });
      window.addEventListener("gamepaddisconnected", (e) => {
        if (e.gamepad.index === this.index) { this.index = null; this.id = null; }
      });
    }
  }

  _pad() {
    if (!this.nav.getGamepads) return null;
    const pads = this.nav.getGamepads();
    if (this.index !== null) {
      const p = pads[this.index];
      if (p && p.connected) return p;
      this.index = null;
      this.id = null;
    }
    for (const p of pads) {
      if (p && p.connected && p.mapping === "standard") {
        this.index = p.index;
        this.id = p.id;
        return p;
      }
    }
    return null;
  }

  /** {v, r, deadman}; zeros without a pad, without the deadman held,. */
  read() {
    const p = this._pad();
    if (!p || p.mapping !== "standard") return {v: 0, r: 0, deadman: false};
    const estop = !!p.buttons[ESTOP_BUTTON]?.pressed;
    if (estop && !this.estopWas) this.onEstop();
    this.estopWas = estop;
    const deadman = !!p.buttons[DEADMAN_BUTTON]?.pressed;
    if (!deadman) return {v: 0, r: 0, deadman: false};
    const [x, y] = deadzone(p.axes[0] ?? 0, p.axes[1] ?? 0);
    return {v: -y, r: x, deadman: true}; // the pad's y axis points down
  }

  /** A short description for the page ("no gamepad" or its id). */
  describe() {
    return this.id ? `gamepad: ${this.id.slice(0, 40)}` : "no gamepad";
  }

  release() { /* the pad's own state is read fresh every time */ }
}
