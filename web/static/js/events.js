// events.js — the event panel: the console's event log (mode and target changes, deadman,
// e-stop and reset, watchdog, freezes, limits, links, operator changes, strain, recordings).
// On every connection it loads `GET /api/events` (the server's recent ring, oldest first) and
// then appends the live `event` frames; newest first, at most MAX_EVENTS kept, filtered by
// level. The same for the operator and observers.

import { el, setText } from './ui.js';

/** Events kept (the server's ring holds as many). */
export const MAX_EVENTS = 500;
export const LEVELS = ['info', 'warning', 'error'];

const key = (e) => `${e.tick}|${e.time}|${e.kind}|${e.message}`;

export class EventPanel {
  /** @param {HTMLElement} root the pane to fill */
  constructor(root) {
    this.root = root;
    /** Oldest first, as the server keeps them. */
    this.events = [];
    this.show = new Set(LEVELS);
    this.loads = 0;
    /** What the previous connection showed (replaced by the server's ring on a reconnect). */
    this.before = new Set();
    this.counts = el('span', { class: 'ev-count', id: 'ev-count' });
    const filters = LEVELS.map((level) => {
      const b = el('button', {
        type: 'button', class: 'btn btn-small btn-toggle ev-filter', 'aria-pressed': 'true', dataset: { level },
        on: { click: () => { this.toggle(level); b.setAttribute('aria-pressed', String(this.show.has(level))); } },
      }, level);
      return b;
    });
    this.list = el('ol', { class: 'ev-list', id: 'ev-list', 'aria-live': 'polite' });
    root.replaceChildren(el('div', { class: 'ev-tools' }, el('span', { class: 'ev-label', text: 'Show' }), ...filters, this.counts), this.list);
    this.render();
  }

  toggle(level) {
    if (this.show.has(level)) this.show.delete(level);
    else this.show.add(level);
    this.render();
  }

  /** A connection opened: the recent ring from the server, then whatever came live meanwhile. */
  async load() {
    const asked = ++this.loads;
    const live = this.events;
    let fetched = [];
    try {
      const r = await fetch('/api/events', { cache: 'no-store' });
      if (!r.ok) throw new Error(`HTTP ${r.status}`);
      const body = await r.json();
      fetched = Array.isArray(body.events) ? body.events : [];
    } catch (e) {
      console.warn(`coop-teleop: GET /api/events failed (${e.message}): showing live events only`);
      return;
    }
    if (asked !== this.loads) return;
    const seen = new Set(fetched.map(key));
    // Live events that arrived while the request ran (or before this connection) are kept
    // unless the ring has them too.
    const merged = [...fetched, ...live.filter((e) => !seen.has(key(e)) && !this.before.has(key(e)))];
    this.events = merged.slice(-MAX_EVENTS);
    this.render();
  }

  /** Called when a connection opens, before `load`: what the last connection showed is replaced. */
  reset() {
    this.before = new Set(this.events.map(key));
    this.load();
  }

  /** One live `event` frame. */
  add(e) {
    this.events.push(e);
    if (this.events.length > MAX_EVENTS) this.events.splice(0, this.events.length - MAX_EVENTS);
    if (this.show.has(e.level)) this.list.prepend(this.row(e));
    while (this.list.childElementCount > MAX_EVENTS) this.list.lastElementChild.remove();
    this.showCounts();
  }

  row(e) {
    const time = Number.isFinite(e.time) ? `${e.time.toFixed(3)} s` : '—';
    return el('li', { class: 'ev-row', dataset: { level: e.level, kind: e.kind } },
      el('span', { class: 'ev-time', text: time, title: `control tick ${e.tick}` }),
      el('span', { class: 'ev-tick', text: `#${e.tick}` }),
      el('span', { class: 'ev-level', text: e.level }),
      el('span', { class: 'ev-kind', text: e.kind.replace(/_/g, ' ') }),
      ...(e.parts ?? []).map((p) => el('span', { class: 'ev-part', text: p })),
      el('span', { class: 'ev-msg', text: e.message }));
  }

  render() {
    const shown = this.events.filter((e) => this.show.has(e.level));
    this.list.replaceChildren(...shown.reverse().map((e) => this.row(e)));
    this.showCounts();
  }

  showCounts() {
    const by = Object.fromEntries(LEVELS.map((l) => [l, 0]));
    for (const e of this.events) if (e.level in by) by[e.level] += 1;
    setText(this.counts, `${this.events.length} events · ${by.warning} warning · ${by.error} error`);
  }
}
