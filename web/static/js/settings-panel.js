// settings-panel.js — the operator's settings overlay: speed scale, stick deadzone, gamepad
// remapping (press the control you want for each axis and action; saved in this browser),
// the group-4 object axes (sent to the server), the input source (this browser or the gamepad
// on the server machine), label display, the clearance between bases, and the rumble and sound
// cues. Built only for the operator.

import { el, setText, toast } from './ui.js';
import { ACTIONS, AXES, AXIS_LABELS, SPEED } from './layout.js';
import { CLEARANCE } from './settings.js';
import { activePad, bindingName, captureControl } from './gamepad.js';

export class SettingsPanel {
  /**
   * @param {HTMLElement} root overlay element
   * @param {object} o
   * @param {import('./settings.js').Settings} o.settings
   * @param {(msg:object)=>boolean} o.send
   */
  constructor(root, { settings, send }) {
    this.root = root;
    this.settings = settings;
    this.send = send;
    this.capture = null;
    root.addEventListener('click', (e) => { if (e.target === root) this.hide(); });
    // Sliders are not re-rendered while being dragged: only a mapping change redraws.
    this.onChange = (e) => { if (!root.hidden && e.detail.key === 'pad') this.render(); };
    settings.addEventListener('change', this.onChange);
  }

  destroy() {
    this.capture?.cancel();
    this.settings.removeEventListener('change', this.onChange);
    this.root.replaceChildren();
    this.root.hidden = true;
  }

  setState(s) {
    const key = `${s.options?.translation_axes}|${s.options?.rotation_axes}|${s.operator?.source}|${s.operator?.server_gamepad}`;
    this.state = s;
    if (key !== this.stateKey) {
      this.stateKey = key;
      if (!this.root.hidden) this.render();
    }
  }

  async remap(kind, name) {
    this.capture?.cancel();
    const prompt = (text) => setText(this.promptEl, text);
    try {
      if (!activePad()) { toast('No gamepad: connect one and press any button first', 'warn'); return; }
      if (kind === 'axis') {
        prompt(`Move the stick for ${AXIS_LABELS[name]} in its + direction, or press the button for +${name}…`);
        this.capture = captureControl();
        const c = await this.capture.promise;
        if (c.axis !== undefined) {
          this.settings.setAxisBinding(name, { axis: c.axis, invert: c.negative });
        } else {
          prompt(`Now press the button for −${name}…`);
          await new Promise((r) => setTimeout(r, 250));
          this.capture = captureControl({ allowAxis: false });
          const n = await this.capture.promise;
          this.settings.setAxisBinding(name, { pos: c.button, neg: n.button });
        }
      } else {
        prompt(`Press the button for “${ACTIONS[name].label}”…`);
        this.capture = captureControl({ allowAxis: false });
        const c = await this.capture.promise;
        this.settings.setButtonBinding(name, c.button);
      }
      toast(`${name} remapped`, 'ok', 2000);
    } catch (e) {
      if (e.message !== 'cancelled') toast(`Remap: ${e.message}`, 'warn');
    } finally {
      this.capture = null;
      if (this.promptEl) prompt('');
    }
  }

  render() {
    const s = this.settings;
    const st = this.state;
    const slider = (id, label, min, max, step, value, fmt, onInput) => {
      const out = el('output', { text: fmt(value) });
      const input = el('input', { type: 'range', id, min, max, step, value, 'data-control': id, on: { input: (e) => { out.textContent = fmt(Number(e.target.value)); onInput(Number(e.target.value)); } } });
      return el('label', { class: 'set-row' }, el('span', { text: label }), input, out);
    };
    const radio = (name, options, current, disabled, onPick) => el('div', { class: 'set-radio', role: 'radiogroup' },
      ...options.map(([value, label]) => el('button', {
        type: 'button', class: `btn btn-seg${current === value ? ' on' : ''}`, 'data-control': `${name}-${value}`,
        disabled: disabled?.(value) ?? false, on: { click: () => onPick(value) },
      }, label)));
    const rows = [
      ...AXES.map((a) => ['axis', a, AXIS_LABELS[a], bindingName(s.pad.axes[a])]),
      ...Object.keys(ACTIONS).map((n) => ['button', n, ACTIONS[n].label, bindingName(s.pad.buttons[n])]),
    ];
    this.promptEl = el('div', { class: 'set-prompt', id: 'remap-prompt' });
    const options = st?.options ?? {};
    const serverPad = Boolean(st?.operator?.server_gamepad);
    this.root.replaceChildren(el('div', { class: 'help-card settings-card', role: 'dialog', 'aria-label': 'Settings' },
      el('div', { class: 'help-head' }, el('h2', { text: 'Settings' }),
        el('span', { class: 'help-note', text: 'Esc is the E-STOP: close with Close or a click outside' }),
        el('button', { type: 'button', class: 'btn', id: 'settings-close', on: { click: () => this.hide() } }, 'Close')),
      el('div', { class: 'help-grid' },
        el('section', {},
          el('h3', { text: 'Input' }),
          slider('set-speed', 'Speed scale', SPEED.min * 100, SPEED.max * 100, SPEED.step * 100, Math.round(s.speed * 100), (v) => `${v} %`, (v) => s.set('speed', v / 100)),
          slider('set-deadzone', 'Stick deadzone', 0, 40, 1, Math.round(s.deadzone * 100), (v) => `${v} %`, (v) => s.set('deadzone', v / 100)),
          el('div', { class: 'set-row' }, el('span', { text: 'Input source' }),
            radio('source', [['browser', 'This browser'], ['server_gamepad', 'Server gamepad']], st?.operator?.source ?? 'browser',
              (v) => v === 'server_gamepad' && !serverPad, (v) => this.send({ type: 'input_source', source: v }))),
          el('h3', { text: 'Group 4 object axes' }),
          el('div', { class: 'set-row' }, el('span', { text: 'Translation' }),
            radio('translation', [['world', 'World'], ['local', 'Object']], options.translation_axes, null,
              (v) => this.send({ type: 'options', translation_axes: v }))),
          el('div', { class: 'set-row' }, el('span', { text: 'Rotation' }),
            radio('rotation', [['local', 'Object'], ['world', 'World']], options.rotation_axes, null,
              (v) => this.send({ type: 'options', rotation_axes: v }))),
          el('h3', { text: 'View' }),
          el('label', { class: 'set-row' }, el('span', { text: 'Labels on every unit' }),
            el('input', { type: 'checkbox', checked: s.showLabels, on: { change: (e) => s.set('showLabels', e.target.checked) } })),
          slider('set-clearance', 'Warn when bases are closer than', CLEARANCE.min * 100, CLEARANCE.max * 100, CLEARANCE.step * 100, Math.round(s.clearance * 100),
            (v) => `${(v / 100).toFixed(2)} m`, (v) => s.set('clearance', v / 100)),
          el('p', { class: 'help-note', text: 'Between the footprints (length × width from the config) of any two bases, from their streamed poses; 0 turns the warning off.' }),
          el('h3', { text: 'Cues' }),
          el('label', { class: 'set-row' }, el('span', { text: 'Gamepad rumble (limit, strain, freeze)' }),
            el('input', { type: 'checkbox', id: 'set-haptics', checked: s.haptics, on: { change: (e) => s.set('haptics', e.target.checked) } })),
          el('label', { class: 'set-row' }, el('span', { text: 'Sound (e-stop, freeze, lost link)' }),
            el('input', { type: 'checkbox', id: 'set-sound', checked: s.sound, on: { change: (e) => s.set('sound', e.target.checked) } }))),
        el('section', { class: 'remap' },
          el('h3', { text: 'Gamepad mapping' }),
          this.promptEl,
          el('table', { class: 'help-table' }, el('tbody', {}, ...rows.map(([kind, name, label, binding]) => el('tr', {},
            el('td', { text: label }), el('td', { text: binding }),
            el('td', {}, el('button', { type: 'button', class: 'btn btn-small', 'data-control': 'remap', on: { click: () => this.remap(kind, name) } }, 'Change')))))),
          el('button', { type: 'button', class: 'btn', id: 'remap-reset', 'data-control': 'remap-reset', on: { click: () => { this.capture?.cancel(); s.resetPad(); } } }, 'Reset mapping and deadzone to defaults')))));
  }

  toggle() { if (this.root.hidden) this.show(); else this.hide(); }

  show() { this.render(); this.root.hidden = false; }

  hide() { this.capture?.cancel(); this.root.hidden = true; }
}
