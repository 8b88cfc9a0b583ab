// The panels' tabs: click or arrow keys (left / right, Home / End) switch; a tab's callback runs
// when it opens (to refresh its list). Touches the DOM only.

/** @param {Record<string, (() => void) | null>} tabs tab button id -> on-open callback */
export function setupTabs(tabs) {
  const ids = Object.keys(tabs);
  const buttons = ids.map((id) => document.getElementById(id));
  function select(i, focus) {
    buttons.forEach((b, j) => {
      const on = i === j;
      b.setAttribute("aria-selected", String(on));
      b.tabIndex = on ? 0 : -1;
      document.getElementById(b.getAttribute("aria-controls")).hidden = !on;
    });
    if (focus) buttons[i].focus();
    const cb = tabs[ids[i]];
    if (cb) cb();
  }
  buttons.forEach((b, i) => {
    b.addEventListener("click", () => select(i, false));
    b.addEventListener("keydown", (ev) => {
      const n = buttons.length;
      const to = {ArrowRight: (i + 1) % n, ArrowLeft: (i - 1 + n) % n, Home: 0, End: n - 1}[ev.key];
      if (to !== undefined) { ev.preventDefault(); select(to, true); }
    });
  });
  buttons.forEach((b, j) => { b.tabIndex = j === 0 ? 0 : -1; });
}
