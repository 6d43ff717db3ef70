// help.js — the help overlay (Back on the gamepad, H or ? on the keyboard, the Help button;
// closed the same ways, with Close or a click outside — for the operator never with Esc, the
// e-stop key):
// the gamepad layout as currently mapped, the keyboard and on-screen layouts, and a short
// reminder of the mode groups and the safety rules. Generated from layout.js, the settings and
// the server's rules (rules.js: the groups' traits, the watchdog).

import { el } from './ui.js';
import { ACTIONS, AXES, AXIS_LABELS, KEYBOARD, ONSCREEN, keyName } from './layout.js';
import { bindingName } from './gamepad.js';
import { allGroups, hasHello, rule } from './rules.js';
import { whatMoves } from './mode.js';
import { pickText } from './units.js';

/** "Group 1: … Groups 2/3: …": what a click picks, groups that pick alike together. */
function pickNote(groups) {
  const alike = new Map();
  for (const t of groups) {
    const text = pickText(t);
    alike.set(text, [...(alike.get(text) ?? []), t.group]);
  }
  return [...alike].map(([text, gs]) => `Group${gs.length > 1 ? 's' : ''} ${gs.join('/')}: ${text}.`).join(' ');
}

function table(rows, head) {
  return el('table', { class: 'help-table' },
    el('thead', {}, el('tr', {}, ...head.map((h) => el('th', { text: h })))),
    el('tbody', {}, ...rows.map(([a, b]) => el('tr', {}, el('td', { text: a }), el('td', { text: b })))));
}

export class Help {
  constructor(root, settings) {
    this.root = root;
    this.settings = settings;
    /** 'operator' | 'observer' | null, and whether an observer may stop: what Esc does. */
    this.role = null;
    this.observerStop = false;
    root.addEventListener('click', (e) => { if (e.target === root) this.hide(); });
  }

  render() {
    const pad = this.settings.pad;
    const padRows = [
      ...AXES.map((a) => [bindingName(pad.axes[a]), AXIS_LABELS[a]]),
      ...Object.entries(ACTIONS).map(([name, a]) => [bindingName(pad.buttons[name]), a.label]),
    ];
    const keyRows = [
      ...AXES.map((a) => [`${KEYBOARD.axes[a].pos.map(keyName).join('/')} / ${KEYBOARD.axes[a].neg.map(keyName).join('/')}`, AXIS_LABELS[a]]),
      ...Object.entries(ACTIONS).map(([name, a]) => [KEYBOARD.buttons[name].map(keyName).join(' · '), a.label]),
      ...KEYBOARD.extra,
    ];
    const close = el('button', { type: 'button', class: 'btn help-close', id: 'help-close', on: { click: () => this.hide() } }, 'Close');
    const observer = this.role === 'observer';
    const esc = observer
      ? `Esc closes this window. ${this.observerStop ? 'You watch; the red E-STOP button at the top latches the e-stop for everyone (only the operator can reset it).' : 'You watch: nothing you press moves or stops anything.'}`
      : 'Esc is the E-STOP, always — with this window open too (any e-stop closes every window, so its banner shows). Close this window with H, ?, Back, Close or a click outside: Esc never just closes a window.';
    this.root.replaceChildren(el('div', { class: 'help-card', role: 'dialog', 'aria-label': 'Help' },
      el('div', { class: 'help-head' }, el('h2', { text: 'Controls' }), close),
      el('p', { class: 'help-esc', id: 'help-esc', text: esc }),
      el('p', { class: 'help-lead' },
        'Nothing moves unless the deadman is held (LB · Space · HOLD TO ENABLE). After connecting, after an e-stop reset and after a change of operator, release it once and press it again. ',
        `Commands older than ${hasHello() ? `${rule('control.watchdog_s')} s` : "the server's watchdog time"} count as zero. The e-stop latches until Reset. Leaving the window (blur, hidden tab) or unplugging the gamepad pauses input: release the deadman and press it again.`),
      el('div', { class: 'help-grid' },
        el('section', {}, el('h3', { text: `Gamepad (standard mapping, deadzone ${Math.round(this.settings.deadzone * 100)} %)` }), table(padRows, ['control', 'action'])),
        el('section', {}, el('h3', { text: 'Keyboard (hold Space to enable)' }), table(keyRows, ['key', 'action'])),
        el('section', {},
          el('h3', { text: 'On screen (mouse, pen or touch)' }), table(ONSCREEN, ['control', 'action']),
          el('h3', { text: 'Mode groups (paper, Table 1)' }),
          table(allGroups().map((t) => [String(t.group), whatMoves(t)]), ['group', 'what moves']),
          el('p', { class: 'help-note', text: `Direct selection: click a unit in the view or the unit list. ${pickNote(allGroups())} Speed scale, deadzone and gamepad remapping live in Settings and are saved in this browser.` }))),
    ));
  }

  toggle() { if (this.root.hidden) this.show(); else this.hide(); }

  show() {
    this.render();
    this.root.hidden = false;
  }

  hide() { this.root.hidden = true; }
}
