// input.js — the operator's input. Samples the gamepad, the keyboard and the on-screen deck at
// the server's command rate (hello.server.command_rate_hz), merges them into one command
// {axes[6], deadman}, applies the speed scale and precision, fires press-edge actions, and hands
// the command to the link worker, which sends `command` at that rate, steadily, while this page
// operates. On page hide, window blur or gamepad
// disconnect it pauses: a zero command with the deadman released goes out at once, and zeros
// keep going out until every deadman input has been released and the page is visible and
// focused again.

import { AXES, ACTIONS, SPEED } from './layout.js';
import { activePad, isCapturing, readPad } from './gamepad.js';

const PRESS_ACTIONS = Object.entries(ACTIONS).filter(([, a]) => a.kind === 'press').map(([n]) => n);

function clamp1(v) { return Math.max(-1, Math.min(1, v)); }

export class InputController extends EventTarget {
  /**
   * @param {object} o
   * @param {import('./link.js').Link} o.conn
   * @param {import('./settings.js').Settings} o.settings
   * @param {import('./keyboard.js').KeyboardInput} o.keyboard
   * @param {(action:string)=>void} o.onAction
   */
  constructor({ conn, settings, keyboard, onAction }) {
    super();
    this.conn = conn;
    this.settings = settings;
    this.keyboard = keyboard;
    this.onAction = onAction;
    this.deck = null;
    this.enabled = false;      // this page operates
    this.browserSource = true; // the server takes browser commands
    this.padId = null;
    this.padHeld = {};
    this.paused = null;        // reason string while paused
    this.blurred = false;
    this.last = { axes: [0, 0, 0, 0, 0, 0], deadman: false, raw: [0, 0, 0, 0, 0, 0], deadmanInput: false, precision: false };
    this.timer = null;
    this.onBlur = () => { this.blurred = true; this.pause('window lost focus'); };
    this.onFocus = () => { this.blurred = false; };
    this.onVisibility = () => { if (document.visibilityState === 'hidden') this.pause('page hidden'); };
    this.onPageHide = () => this.pause('page hidden');
    this.onPadGone = (e) => {
      if (!this.padId || !e.gamepad || e.gamepad.id === this.padId) this.pause('gamepad disconnected');
    };
    window.addEventListener('blur', this.onBlur);
    window.addEventListener('focus', this.onFocus);
    document.addEventListener('visibilitychange', this.onVisibility);
    window.addEventListener('pagehide', this.onPageHide);
    window.addEventListener('gamepaddisconnected', this.onPadGone);
  }

  /** Samples the inputs `hz` times a second from now on (the server's command rate). */
  start(hz) {
    this.period = 1000 / hz;
    if (this.timer) return;
    let next = performance.now();
    const loop = () => {
      this.tick();
      next += this.period;
      const now = performance.now();
      if (next < now - 5 * this.period) next = now; // throttled (hidden tab): do not burst to catch up
      this.timer = setTimeout(loop, Math.max(0, next - now));
    };
    loop();
  }

  stop() {
    clearTimeout(this.timer);
    this.timer = null;
  }

  setDeck(deck) { this.deck = deck; }

  setEnabled(on) {
    if (on && !this.enabled) this.pause('new operator session'); // the server asks for a release too
    this.enabled = on;
  }

  /** Pauses motion: zero command now, deadman released until every deadman input is let go. */
  pause(reason) {
    this.deck?.releaseAll();
    const was = this.paused;
    this.paused = reason;
    if (!was) this.dispatchEvent(new CustomEvent('paused', { detail: { reason } }));
    this.last = { ...this.last, axes: [0, 0, 0, 0, 0, 0], deadman: false };
    this.conn.setInput([0, 0, 0, 0, 0, 0], false, this.sending(), true);
  }

  /** Commands go out only while this page operates and the server takes browser commands. */
  sending() { return this.enabled && this.browserSource; }

  /** The command rate the link actually achieved over the last second, Hz. */
  rate() { return this.conn.rate; }

  readPad() {
    const pad = activePad();
    if (!pad) {
      if (this.padId) {
        this.padId = null;
        this.pause('gamepad disconnected');
      }
      this.padHeld = {};
      return null;
    }
    const r = readPad(pad, this.settings.pad, this.settings.deadzone);
    if (this.padId !== pad.id) {
      // A new pad: what is held now is not a press.
      this.padId = pad.id;
      this.padMapping = pad.mapping;
      this.padHeld = r.held;
      return r;
    }
    if (!isCapturing()) {
      for (const action of PRESS_ACTIONS) {
        if (r.held[action] && !this.padHeld[action]) this.fire(action);
      }
    }
    this.padHeld = r.held;
    return r;
  }

  fire(action) {
    if (this.enabled || action === 'help') this.onAction(action);
  }

  tick() {
    const sources = [this.readPad(), this.keyboard.read(), this.deck?.read()].filter(Boolean);
    const raw = AXES.map((_, i) => clamp1(sources.reduce((s, src) => s + src.axes[i], 0)));
    const deadmanInput = sources.some((s) => s.held.deadman);
    const precision = sources.some((s) => s.held.precision);
    if (this.paused && !deadmanInput && !this.blurred && document.visibilityState === 'visible') {
      this.paused = null;
      this.dispatchEvent(new CustomEvent('paused', { detail: { reason: null } }));
    }
    const deadman = deadmanInput && !this.paused;
    const scale = this.settings.speed * (precision ? SPEED.precision : 1);
    const axes = deadman ? raw.map((v) => Math.round(clamp1(v * scale) * 1e4) / 1e4 || 0) : [0, 0, 0, 0, 0, 0];
    const released = this.last.deadman && !deadman;
    this.last = { axes, deadman, raw, deadmanInput, precision };
    // A release goes out at once, not in the link's next command slot.
    this.conn.setInput(axes, deadman, this.sending(), released);
    this.dispatchEvent(new CustomEvent('tick', { detail: this.last }));
  }

  destroy() {
    this.stop();
    window.removeEventListener('blur', this.onBlur);
    window.removeEventListener('focus', this.onFocus);
    document.removeEventListener('visibilitychange', this.onVisibility);
    window.removeEventListener('pagehide', this.onPageHide);
    window.removeEventListener('gamepaddisconnected', this.onPadGone);
  }
}
