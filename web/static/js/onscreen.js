// onscreen.js — the on-screen control deck for the operator: two virtual sticks, hold buttons
// for z and roll, the hold-to-enable deadman, cycle group/target, e-stop, reset, precision and
// the speed scale. Pointer events throughout, so mouse, pen and (multi-)touch all work: each
// control follows its own pointer, captured until release. Only built for the operator.

import { el } from './ui.js';
import { SPEED } from './layout.js';

const STICK_DEADZONE = 0.05;

/**
 * Follows one pointer on `node` from down to up: `start(e)` and `move(e)` for that pointer only,
 * `end()` on up, cancel or lost capture. Returns a function that forgets the pointer.
 */
function followPointer(node, { start, move = () => {}, end }) {
  let id = null;
  const finish = (e) => { if (e.pointerId === id) { id = null; end(); } };
  node.addEventListener('pointerdown', (e) => {
    if (id !== null) return;
    e.preventDefault();
    id = e.pointerId;
    try { node.setPointerCapture(e.pointerId); } catch { /* synthetic pointer */ }
    start(e);
  });
  node.addEventListener('pointermove', (e) => { if (e.pointerId === id) move(e); });
  node.addEventListener('pointerup', finish);
  node.addEventListener('pointercancel', finish);
  node.addEventListener('lostpointercapture', finish);
  return () => { id = null; };
}

/** A virtual stick: value x (right +) and y (up +), each in [-1, 1], inside the unit circle. */
class Stick {
  constructor(name, caption, hints) {
    this.x = 0;
    this.y = 0;
    this.knob = el('div', { class: 'stick-knob' });
    this.base = el('div', { class: 'stick-base' },
      el('span', { class: 'stick-hint stick-hint-up', text: hints.up }),
      el('span', { class: 'stick-hint stick-hint-down', text: hints.down }),
      el('span', { class: 'stick-hint stick-hint-left', text: hints.left }),
      el('span', { class: 'stick-hint stick-hint-right', text: hints.right }),
      this.knob);
    this.el = el('div', {
      class: 'stick', id: `stick-${name}`, 'data-control': 'stick', role: 'slider',
      'aria-label': caption,
    }, this.base, el('div', { class: 'stick-caption', text: caption }));
    this.forget = followPointer(this.base, {
      start: (e) => { this.base.classList.add('active'); this.track(e); },
      move: (e) => this.track(e),
      end: () => this.release(),
    });
  }

  track(e) {
    const r = this.base.getBoundingClientRect();
    const radius = r.width / 2 - this.knob.offsetWidth / 4;
    let dx = e.clientX - (r.left + r.width / 2);
    let dy = e.clientY - (r.top + r.height / 2);
    const len = Math.hypot(dx, dy);
    if (len > radius) { dx *= radius / len; dy *= radius / len; }
    this.x = dx / radius;
    this.y = -dy / radius;
    this.knob.style.transform = `translate(${dx}px, ${dy}px)`;
  }

  release() {
    this.forget();
    this.x = 0;
    this.y = 0;
    this.knob.style.transform = '';
    this.base.classList.remove('active');
  }

  value() {
    const len = Math.hypot(this.x, this.y);
    if (len <= STICK_DEADZONE) return { x: 0, y: 0 };
    const k = Math.min(1, (len - STICK_DEADZONE) / (1 - STICK_DEADZONE)) / len;
    return { x: this.x * k, y: this.y * k };
  }
}

/** A button that is "on" while a pointer holds it. */
class HoldButton {
  constructor(attrs, ...children) {
    this.held = false;
    this.el = el('button', { type: 'button', ...attrs, 'data-control': attrs['data-control'] ?? 'hold' }, ...children);
    this.forget = followPointer(this.el, {
      start: () => { this.held = true; this.el.classList.add('held'); },
      end: () => this.release(),
    });
    this.el.addEventListener('contextmenu', (e) => e.preventDefault());
  }

  release() {
    this.forget();
    this.held = false;
    this.el.classList.remove('held');
  }
}

export class Deck {
  /**
   * @param {HTMLElement} container
   * @param {object} o
   * @param {(action:string)=>void} o.onAction
   * @param {import('./settings.js').Settings} o.settings
   */
  constructor(container, { onAction, settings }) {
    this.settings = settings;
    this.precision = false;
    this.left = new Stick('left', 'MOVE  x / y', { up: '+x', down: '−x', left: '+y', right: '−y' });
    this.right = new Stick('right', 'TURN  yaw / pitch', { up: '+pitch', down: '−pitch', left: '+yaw', right: '−yaw' });
    this.zUp = new HoldButton({ class: 'btn btn-hold', id: 'btn-z-up', title: 'z up (hold)' }, 'Z ▲');
    this.zDown = new HoldButton({ class: 'btn btn-hold', id: 'btn-z-down', title: 'z down (hold)' }, 'Z ▼');
    this.rollNeg = new HoldButton({ class: 'btn btn-hold', id: 'btn-roll-neg', title: 'roll − (hold)' }, 'Roll ◀');
    this.rollPos = new HoldButton({ class: 'btn btn-hold', id: 'btn-roll-pos', title: 'roll + (hold)' }, 'Roll ▶');
    this.deadmanText = el('span', { class: 'deadman-text', text: 'HOLD TO ENABLE' });
    this.deadmanSub = el('span', { class: 'deadman-sub', text: 'deadman · LB · Space' });
    this.deadman = new HoldButton({ class: 'deadman', id: 'btn-deadman', 'data-control': 'deadman', title: 'Deadman: hold to enable motion' },
      this.deadmanText, this.deadmanSub);
    const action = (name, label, attrs = {}) => el('button', {
      type: 'button', class: 'btn', 'data-control': name, ...attrs,
      on: { click: () => onAction(name) },
    }, label);
    this.precisionBtn = el('button', {
      type: 'button', class: 'btn btn-toggle', id: 'btn-precision', 'data-control': 'precision',
      'aria-pressed': 'false', title: 'Precision: all axes ×0.25',
      on: { click: () => { this.precision = !this.precision; this.precisionBtn.setAttribute('aria-pressed', String(this.precision)); } },
    }, 'Precision ×¼');
    this.speedValue = el('output', { class: 'speed-value' });
    this.speed = el('input', {
      type: 'range', id: 'speed', min: SPEED.min * 100, max: SPEED.max * 100, step: SPEED.step * 100,
      'data-control': 'speed', 'aria-label': 'Speed scale',
      on: { input: () => settings.set('speed', Number(this.speed.value) / 100) },
    });
    this.estop = el('button', {
      type: 'button', class: 'btn-estop', id: 'btn-estop', 'data-control': 'estop', title: 'Emergency stop (B · Esc)',
      on: { pointerdown: (e) => { e.preventDefault(); onAction('estop'); }, keydown: (e) => { if (e.key === 'Enter') onAction('estop'); } },
    }, 'E-STOP');
    this.el = el('div', { class: 'deck-inner' },
      el('div', { class: 'deck-col deck-stick' }, this.left.el),
      el('div', { class: 'deck-col deck-pairs' },
        el('div', { class: 'pair' }, this.zUp.el, this.zDown.el),
        el('div', { class: 'pair' }, this.rollNeg.el, this.rollPos.el),
        this.precisionBtn),
      el('div', { class: 'deck-col deck-centre' }, this.deadman.el),
      el('div', { class: 'deck-col deck-actions' },
        el('div', { class: 'pair' },
          action('cycle_group', 'Group ⟳', { id: 'btn-cycle-group', title: 'Cycle mode group (Y · G)' }),
          action('cycle_target', 'Target ⟳', { id: 'btn-cycle-target', title: 'Cycle target (A · T)' })),
        el('label', { class: 'speed' }, el('span', { text: 'Speed' }), this.speed, this.speedValue),
        el('div', { class: 'pair' },
          action('reset', 'Reset', { id: 'btn-reset', title: 'Reset the e-stop (Start · Enter)' }),
          this.estop)),
      el('div', { class: 'deck-col deck-stick' }, this.right.el));
    container.replaceChildren(this.el);
    this.container = container;
    this.onSettings = () => this.showSpeed();
    settings.addEventListener('change', this.onSettings);
    this.showSpeed();
  }

  showSpeed() {
    const pct = Math.round(this.settings.speed * 100);
    if (Number(this.speed.value) !== pct) this.speed.value = String(pct);
    this.speedValue.textContent = `${pct} %`;
  }

  /** Axes from the sticks and hold buttons, and the held actions. */
  read() {
    const l = this.left.value();
    const r = this.right.value();
    const axes = [
      l.y, // up = forward
      -l.x, // left = +y
      (this.zUp.held ? 1 : 0) - (this.zDown.held ? 1 : 0),
      (this.rollPos.held ? 1 : 0) - (this.rollNeg.held ? 1 : 0),
      r.y, // up = +pitch
      -r.x, // left = +yaw
    ];
    return { axes, held: { deadman: this.deadman.held, precision: this.precision } };
  }

  /** Releases every stick and hold button (window blur, page hide). */
  releaseAll() {
    this.left.release();
    this.right.release();
    for (const b of [this.zUp, this.zDown, this.rollNeg, this.rollPos, this.deadman]) b.release();
  }

  /**
   * Shows the deadman's state (main.js's deadmanState, from the same verdict as the strip):
   * `{name, sub}`, name one of idle, enabled, moving, limited, strain, frozen, rearm, paused,
   * estop, stale, offline; `sub` an optional second line.
   */
  showDeadman({ name, sub }) {
    const text = {
      idle: 'HOLD TO ENABLE', enabled: 'ENABLED', moving: 'MOVING', limited: 'LIMITED', strain: 'STRAIN',
      frozen: 'FROZEN', rearm: 'RELEASE, THEN HOLD', paused: 'RELEASE, THEN HOLD', estop: 'E-STOP LATCHED',
      stale: 'NO DATA', offline: 'NO LINK',
    }[name] ?? 'HOLD TO ENABLE';
    const second = sub ?? (name === 'offline' ? 'connection lost — nothing is sent' : name === 'stale' ? 'no state from the server' : 'deadman · LB · Space');
    if (this.deadmanText.textContent !== text) this.deadmanText.textContent = text;
    if (this.deadmanSub.textContent !== second) this.deadmanSub.textContent = second;
    if (this.deadman.el.dataset.state !== name) this.deadman.el.dataset.state = name;
  }

  destroy() {
    this.settings.removeEventListener('change', this.onSettings);
    this.releaseAll();
    this.el.remove();
  }
}
