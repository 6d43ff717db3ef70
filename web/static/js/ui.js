// ui.js — small DOM helpers shared by the panels: element construction, toasts, number
// formatting (limit margins in their units), and part-id helpers. No state of its own beyond the
// toast container.

import { warnOnce } from './rules.js';

/**
 * Creates an element. `attrs`: `class`, `text`, `dataset` (object), `on` (event → handler),
 * anything else is set as an attribute (`true` sets it empty, `false`/`null` skips it).
 */
export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === null || v === undefined || v === false) continue;
    if (k === 'class') node.className = v;
    else if (k === 'text') node.textContent = v;
    else if (k === 'dataset') Object.assign(node.dataset, v);
    else if (k === 'on') for (const [ev, fn] of Object.entries(v)) node.addEventListener(ev, fn);
    else node.setAttribute(k, v === true ? '' : String(v));
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return node;
}

/** Sets text only when it changed (cheap at 30 Hz). */
export function setText(node, text) {
  if (node.textContent !== text) node.textContent = text;
}

/** Toggles a class only when needed. */
export function setClass(node, cls, on) {
  if (node.classList.contains(cls) !== Boolean(on)) node.classList.toggle(cls, Boolean(on));
}

let toastBox = null;
const recent = new Map();

/** A transient message at the bottom right; identical messages within 1.5 s are merged. */
export function toast(message, kind = 'info', ttl = 4500) {
  toastBox ??= document.getElementById('toasts');
  if (!toastBox) return;
  const now = performance.now();
  const prev = recent.get(message);
  if (prev && now - prev.at < 1500 && prev.node.isConnected) {
    prev.at = now;
    prev.count += 1;
    prev.node.dataset.count = `×${prev.count}`;
    return;
  }
  const node = el('div', { class: `toast toast-${kind}`, role: 'status', text: message });
  toastBox.append(node);
  const entry = { at: now, node, count: 1 };
  recent.set(message, entry);
  setTimeout(() => {
    node.classList.add('toast-out');
    setTimeout(() => { node.remove(); if (recent.get(message) === entry) recent.delete(message); }, 400);
  }, ttl);
}

/** Fixed-point formatting with a sign-safe minus; '—' for missing values. */
export function num(v, digits = 2) {
  if (v === null || v === undefined || !Number.isFinite(v)) return '—';
  return v.toFixed(digits).replace('-', '−');
}

/**
 * A limit's margin (`state.safety.limits[]`) in the unit the state gives it: "m", "m/s" and
 * "rad/s" as numbers with a word for the sign ("0.012 m over", "0.004 m/s to spare"), "fraction" (of the limit) as
 * a percentage ("−12 % of the limit") — or, past twice the limit, as how many times the limit
 * was asked ("asked 36× the limit": the margin is 1 − asked/limit).
 */
export function limitMargin(l) {
  if (l.unit === 'fraction') {
    if (Number.isFinite(l.margin) && l.margin < -1) return `asked ${num(1 - l.margin, 0)}× the limit`;
    return `${num(l.margin * 100, 0)} % of the limit`;
  }
  if (typeof l.unit !== 'string') {
    warnOnce(`limit unit ${l.kind}`, `a ${l.kind} limit came without its unit: its margin is shown bare`);
    return `${num(l.margin, 3)} (unit unknown)`;
  }
  return `${num(Math.abs(l.margin), 3)} ${l.unit} ${l.margin < 0 ? 'over' : 'to spare'}`;
}

/** Large integers (mode counts) with thin-space grouping; huge ones in exponent form. */
export function count(v) {
  if (!Number.isFinite(v)) return '—';
  if (v >= 1e15) return v.toExponential(3);
  return Math.round(v).toLocaleString('en-GB').replace(/,/g, '\u2009');
}

/** `husky.arm` → { unit: 'husky', part: 'arm' }. */
export function splitPart(id) {
  const i = id.lastIndexOf('.');
  return { unit: id.slice(0, i), part: id.slice(i + 1) };
}
