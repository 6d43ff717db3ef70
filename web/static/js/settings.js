// settings.js — the preferences of this browser, saved in localStorage: speed scale, stick
// deadzone, the gamepad mapping (remapping), view toggles (reach, labels, follow, the camera of
// each system), the clearance under which two bases are "too close", and the haptic and sound
// cues. Emits `change` with the changed key.

import { DEFAULT_PAD, SPEED, DEFAULT_DEADZONE, AXES, ACTIONS } from './layout.js';

const KEY = 'coop-teleop.settings.v1';

function clone(v) { return JSON.parse(JSON.stringify(v)); }

function validBinding(b) {
  if (!b || typeof b !== 'object') return false;
  if (Number.isInteger(b.axis)) return b.axis >= 0 && b.axis < 16;
  return Number.isInteger(b.pos) && Number.isInteger(b.neg);
}

/** A stored mapping merged over the defaults, dropping anything malformed. */
function sanePad(stored) {
  const pad = clone(DEFAULT_PAD);
  if (!stored || typeof stored !== 'object') return pad;
  for (const a of AXES) {
    const b = stored.axes?.[a];
    if (validBinding(b)) pad.axes[a] = Number.isInteger(b.axis)
      ? { axis: b.axis, invert: Boolean(b.invert) } : { pos: b.pos, neg: b.neg };
  }
  for (const name of Object.keys(ACTIONS)) {
    const i = stored.buttons?.[name];
    if (Number.isInteger(i) && i >= 0 && i < 32) pad.buttons[name] = i;
  }
  return pad;
}

function clamp(v, lo, hi) { return Math.min(hi, Math.max(lo, v)); }

/** The clearance between two bases' footprints under which the view warns, metres. */
export const CLEARANCE = { min: 0, max: 2, step: 0.05, default: 0.3 };

/** A saved camera: finite numbers where numbers belong, else null. */
function saneCamera(c) {
  const vec = (v) => Array.isArray(v) && v.length === 3 && v.every(Number.isFinite);
  if (!c || typeof c !== 'object' || !vec(c.position) || !vec(c.target)) return null;
  if (!vec(c.top) || !Number.isFinite(c.topZoom) || !Number.isFinite(c.topHalf)) return null;
  return { position: c.position, target: c.target, top: c.top, topZoom: c.topZoom, topHalf: c.topHalf };
}

export class Settings extends EventTarget {
  constructor() {
    super();
    this.speed = SPEED.default;
    this.deadzone = DEFAULT_DEADZONE;
    this.pad = clone(DEFAULT_PAD);
    this.showReach = false;
    this.showLabels = true;
    this.view = 'orbit';
    this.follow = false;
    this.cameras = {};
    this.clearance = CLEARANCE.default;
    this.haptics = true;
    this.sound = false;
    this.load();
  }

  load() {
    let s = null;
    try { s = JSON.parse(localStorage.getItem(KEY) ?? 'null'); } catch { s = null; }
    if (!s || typeof s !== 'object') return;
    if (Number.isFinite(s.speed)) this.speed = clamp(Math.round(s.speed * 10) / 10, SPEED.min, SPEED.max);
    if (Number.isFinite(s.deadzone)) this.deadzone = clamp(s.deadzone, 0, 0.5);
    this.pad = sanePad(s.pad);
    if (typeof s.showReach === 'boolean') this.showReach = s.showReach;
    if (typeof s.showLabels === 'boolean') this.showLabels = s.showLabels;
    if (s.view === 'orbit' || s.view === 'top') this.view = s.view;
    if (typeof s.follow === 'boolean') this.follow = s.follow;
    if (Number.isFinite(s.clearance)) this.clearance = clamp(s.clearance, CLEARANCE.min, CLEARANCE.max);
    if (typeof s.haptics === 'boolean') this.haptics = s.haptics;
    if (typeof s.sound === 'boolean') this.sound = s.sound;
    if (s.cameras && typeof s.cameras === 'object') {
      for (const [k, c] of Object.entries(s.cameras).slice(0, 20)) {
        const ok = saneCamera(c);
        if (ok) this.cameras[k] = ok;
      }
    }
  }

  save() {
    const s = {
      speed: this.speed, deadzone: this.deadzone, pad: this.pad,
      showReach: this.showReach, showLabels: this.showLabels, view: this.view, follow: this.follow,
      clearance: this.clearance, haptics: this.haptics, sound: this.sound, cameras: this.cameras,
    };
    try { localStorage.setItem(KEY, JSON.stringify(s)); } catch { /* private mode: not kept */ }
  }

  set(key, value) {
    if (key === 'speed') value = clamp(Math.round(value * 10) / 10, SPEED.min, SPEED.max);
    if (key === 'deadzone') value = clamp(value, 0, 0.5);
    if (key === 'clearance') value = clamp(value, CLEARANCE.min, CLEARANCE.max);
    if (this[key] === value) return;
    this[key] = value;
    this.save();
    this.dispatchEvent(new CustomEvent('change', { detail: { key, value } }));
  }

  /** The camera saved for system `key` (null: none). */
  camera(key) { return this.cameras[key] ?? null; }

  /** Saves the camera of system `key` (without a `change` event: it moves all the time). */
  saveCamera(key, camera) {
    const ok = saneCamera(camera);
    if (!ok) return;
    this.cameras = { ...this.cameras, [key]: ok };
    this.save();
  }

  /** Forgets the camera of system `key`. */
  forgetCamera(key) {
    const { [key]: _gone, ...rest } = this.cameras;
    this.cameras = rest;
    this.save();
  }

  /** Steps the speed scale by ±10 %. */
  stepSpeed(dir) {
    this.set('speed', this.speed + dir * SPEED.step);
  }

  setAxisBinding(axis, binding) {
    this.pad = clone(this.pad);
    this.pad.axes[axis] = binding;
    this.save();
    this.dispatchEvent(new CustomEvent('change', { detail: { key: 'pad' } }));
  }

  /** Binds `action` to button `index`; an action that had that button gets this one's old button. */
  setButtonBinding(action, index) {
    this.pad = clone(this.pad);
    const old = this.pad.buttons[action];
    for (const [other, i] of Object.entries(this.pad.buttons)) {
      if (other !== action && i === index) this.pad.buttons[other] = old;
    }
    this.pad.buttons[action] = index;
    this.save();
    this.dispatchEvent(new CustomEvent('change', { detail: { key: 'pad' } }));
  }

  resetPad() {
    this.pad = clone(DEFAULT_PAD);
    this.deadzone = DEFAULT_DEADZONE;
    this.save();
    this.dispatchEvent(new CustomEvent('change', { detail: { key: 'pad' } }));
  }
}
