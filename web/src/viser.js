// The embedded viser 3-D view: an iframe on the same host at the server's viser port.
// viser's client reconnects only while its own document has focus, so after the page's socket
// comes back from a drop the iframe is loaded again. Touches the DOM only.

export class ViserView {
  /** @param {HTMLIFrameElement} frame @param {HTMLElement} offNote @param {HTMLButtonElement} toggle */
  constructor(frame, offNote, toggle) {
    this.frame = frame;
    this.offNote = offNote;
    this.toggle = toggle;
    this.url = null;
    this.shown = true;
    this.loads = 0;
    toggle.addEventListener("click", () => this.setShown(!this.shown));
  }

  /** The viser port from the welcome; loads the iframe when the URL changed or `reload`. */
  setPort(port, reload = false) {
    if (!port) return;
    const url = `${location.protocol}//${location.hostname}:${port}/`;
    const changed = url !== this.url;
    this.url = url;
    if (this.shown && (changed || reload)) this._load();
  }

  _load() {
    this.loads += 1;
    this.frame.src = "about:blank"; // assigning the same URL again would not reload it
    requestAnimationFrame(() => { if (this.shown && this.url) this.frame.src = this.url; });
  }

  /** Show or hide the view; hidden, the iframe is emptied so it costs nothing (software WebGL). */
  setShown(shown) {
    this.shown = shown;
    this.toggle.setAttribute("aria-pressed", String(shown));
    this.toggle.textContent = shown ? "Hide 3-D view" : "Show 3-D view";
    this.offNote.hidden = shown;
    this.frame.hidden = !shown;
    if (shown && this.url) this._load();
    else if (!shown) this.frame.src = "about:blank";
  }
}
