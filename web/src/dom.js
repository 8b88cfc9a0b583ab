// Small DOM helpers shared by the DOM modules.

/** document.getElementById, throwing a clear error when the page lacks the element. */
export function $(id) {
  const el = document.getElementById(id);
  if (!el) throw new Error(`the page has no #${id}`);
  return el;
}

/** Set textContent only when it changes (no layout work at 60 fps for unchanged text). */
export function setText(el, text) {
  const s = String(text);
  if (el.textContent !== s) el.textContent = s;
}

/** Show or hide an element (the hidden attribute), only when it changes. */
export function show(el, visible) {
  if (el.hidden === visible) el.hidden = !visible;
}

/** A number with a fixed count of decimals and a real minus sign; "–" when not finite. */
export function fmt(x, digits = 2) {
  if (typeof x !== "number" || !Number.isFinite(x)) return "–";
  return x.toFixed(digits).replace("-", "−");
}

/** A loss / MSE: 4 significant digits, exponent form below 0.001; "–" when not finite. */
export function fmtLoss(x) {
  if (typeof x !== "number" || !Number.isFinite(x)) return "–";
  return (Math.abs(x) < 1e-3 && x !== 0 ? x.toExponential(2) : x.toPrecision(4)).replace("-", "−");
}

/** Create an element: el("button", {type: "button", onclick}, "text"). */
export function el(tag, props = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(props)) {
    if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else if (k === "class") e.className = v;
    else if (k in e && typeof v !== "string") e[k] = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
}

/** A message line: the text, styled as an error or not; it stays until the next one. */
export function say(target, text, isError = false) {
  setText(target, text);
  target.classList.toggle("error", isError);
}
