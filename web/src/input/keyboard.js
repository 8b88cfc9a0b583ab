// The keyboard: WASD or the arrows while held (also the deadman), Shift for full scale.
// Space is the e-stop (a callback, not an input). Touches the DOM only.
// read() -> {v, r, deadman}: W/↑ forward, S/↓ back, D/→ turns right (r > 0), A/← left.

const FORWARD = new Set(["KeyW", "ArrowUp"]);
const BACK = new Set(["KeyS", "ArrowDown"]);
const RIGHT = new Set(["KeyD", "ArrowRight"]);
const LEFT = new Set(["KeyA", "ArrowLeft"]);
const DRIVE = new Set([...FORWARD, ...BACK, ...RIGHT, ...LEFT]);

/** True when a key press belongs to a form field (typing a label must not drive). */
function isTyping(target) {
  if (!(target instanceof HTMLElement)) return false;
  const tag = target.tagName;
  return tag === "INPUT" || tag === "TEXTAREA" || tag === "SELECT" || target.isContentEditable;
}

export class Keyboard {
  /**
   * @param {Window} win @param {{onEstop: () => void, scale?: number}} opts
   *   scale: |v| and |r| from one key (Shift: 1.0)
   */
  constructor(win, {onEstop, scale = 0.7}) {
    this.held = new Set();
    this.shift = false;
    this.scale = scale;
    win.addEventListener("keydown", (ev) => {
      if (ev.code === "Space") {
        // the e-stop works everywhere except while typing text
        if (isTyping(ev.target) && ev.target.tagName !== "SELECT") return;
        ev.preventDefault();
        if (!ev.repeat) onEstop();
        return;
      }
      this.shift = ev.shiftKey;
      if (!DRIVE.has(ev.code) || ev.defaultPrevented || isTyping(ev.target) || ev.ctrlKey
          || ev.metaKey || ev.altKey) return;
      ev.preventDefault();
      this.held.add(ev.code);
    });
    win.addEventListener("keyup", (ev) => {
      this.shift = ev.shiftKey;
      if (ev.code === "Space" && !isTyping(ev.target)) ev.preventDefault();
      this.held.delete(ev.code);
    });
  }

  _axis(pos, neg) {
    let a = 0;
    for (const k of this.held) {
      if (pos.has(k)) a += 1;
      else if (neg.has(k)) a -= 1;
    }
    return Math.max(-1, Math.min(1, a)) * (this.shift ? 1 : this.scale);
  }

  /** {v, r, deadman}: deadman while any drive key is held. */
  read() {
    if (this.held.size === 0) return {v: 0, r: 0, deadman: false};
    return {v: this._axis(FORWARD, BACK), r: this._axis(RIGHT, LEFT), deadman: true};
  }

  /** Forget held keys (the window lost focus: their keyup will never come). */
  release() {
    this.held.clear();
    this.shift = false;
  }
}
