// dock.js — the drawer at the bottom of the 3D view that holds the plot panel and the event
// panel as two tabs, with the recording's indicator (and the operator's record toggle) in its
// tab bar. Closed, only the tab bar shows, in the view's bottom right corner; open, the drawer
// covers the lower part of the view (on a phone most of it) and never the deck, where the
// deadman and the e-stop are. Open or closed, and which tab, is kept in this browser.

import { el } from './ui.js';
import { PlotPanel } from './plots.js';
import { EventPanel } from './events.js';
import { RecordBox } from './record.js';

const KEY = 'coop-teleop.dock';
const TABS = [['plots', 'Plots'], ['events', 'Events']];

function saved() {
  try {
    const v = JSON.parse(localStorage.getItem(KEY) ?? '{}');
    return { open: v.open === true, tab: TABS.some(([t]) => t === v.tab) ? v.tab : 'plots' };
  } catch {
    return { open: false, tab: 'plots' };
  }
}

export class Dock {
  /**
   * @param {HTMLElement} root the drawer element (inside the view)
   * @param {(msg: object) => boolean} send sends a message as the operator
   */
  constructor(root, send) {
    this.root = root;
    const s = saved();
    this.open = s.open;
    this.tab = s.tab;
    this.tabs = new Map(TABS.map(([id, label]) => [id, el('button', {
      type: 'button', class: 'btn btn-small dock-tab', id: `dock-tab-${id}`, role: 'tab', dataset: { tab: id },
      on: { click: () => this.select(id) },
    }, label)]));
    const recSlot = el('div', { class: 'dock-rec' });
    this.closeBtn = el('button', { type: 'button', class: 'btn btn-small dock-close', id: 'dock-close', title: 'Close the panel (P)', on: { click: () => this.setOpen(false) } }, '▾');
    const bar = el('div', { class: 'dock-bar', role: 'tablist' }, ...this.tabs.values(), recSlot, this.closeBtn);
    this.plotPane = el('div', { class: 'dock-pane', id: 'dock-plots', role: 'tabpanel' });
    this.eventPane = el('div', { class: 'dock-pane', id: 'dock-events', role: 'tabpanel' });
    root.replaceChildren(bar, this.plotPane, this.eventPane);
    this.plots = new PlotPanel(this.plotPane, () => this.open && this.tab === 'plots');
    this.events = new EventPanel(this.eventPane);
    this.record = new RecordBox(recSlot, send);
    this.apply();
  }

  /** Shows a tab (opening the drawer); the open tab's button closes it. */
  select(tab) {
    if (this.open && this.tab === tab) { this.setOpen(false); return; }
    this.tab = tab;
    this.setOpen(true);
  }

  /** Opens or closes the drawer (P), on the current tab. */
  toggle() { this.setOpen(!this.open); }

  setOpen(open) {
    this.open = open;
    this.apply();
    try { localStorage.setItem(KEY, JSON.stringify({ open: this.open, tab: this.tab })); } catch { /* private mode: not kept */ }
  }

  apply() {
    this.root.dataset.open = String(this.open);
    this.root.dataset.tab = this.tab;
    for (const [id, b] of this.tabs) b.setAttribute('aria-selected', String(this.open && id === this.tab));
    this.plotPane.hidden = !(this.open && this.tab === 'plots');
    this.eventPane.hidden = !(this.open && this.tab === 'events');
    this.closeBtn.hidden = !this.open;
    if (this.open && this.tab === 'plots') this.plots.onShow();
  }
}
