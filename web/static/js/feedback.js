// feedback.js — cues the operator feels and hears, on the edges of what the strip shows: the
// gamepad rumbles (Gamepad API `vibrationActuator.playEffect('dual-rumble')`) when a limit
// starts acting, the grasp strain reaches its warning level, or motion freezes; a short sound
// (Web Audio) on an e-stop, a freeze and a lost link. Each is switched in Settings (`haptics`
// on by default, `sound` off); the audio context is made on the first key or touch, as
// browsers require.

import { activePad } from './gamepad.js';
import { strainLevel } from './verdict.js';

/** Rumbles per cue: duration ms, strong and weak motor magnitudes. */
const RUMBLE = {
  limit: { duration: 120, strongMagnitude: 0.2, weakMagnitude: 0.6 },
  strain: { duration: 250, strongMagnitude: 0.5, weakMagnitude: 0.8 },
  freeze: { duration: 400, strongMagnitude: 1.0, weakMagnitude: 1.0 },
};
/** Tones per cue: [frequency Hz, duration s] played one after the other. */
const TONES = {
  estop: [[880, 0.12], [440, 0.12], [880, 0.12], [440, 0.25]],
  freeze: [[520, 0.15], [390, 0.3]],
  link: [[300, 0.2], [220, 0.4]],
};
/** The same cue no more often than this, ms. */
const REPEAT_MS = 600;

export class Feedback {
  /** @param {import('./settings.js').Settings} settings */
  constructor(settings) {
    this.settings = settings;
    this.enabled = false;
    this.prev = null;
    this.last = new Map();
    this.audio = null;
    this.unlock = () => {
      if (this.audio || !this.settings.sound) return;
      try { this.audio = new AudioContext(); } catch { this.audio = null; }
    };
    window.addEventListener('pointerdown', this.unlock, true);
    window.addEventListener('keydown', this.unlock, true);
  }

  /** Cues only while this page operates. */
  setEnabled(on) {
    this.enabled = on;
    this.prev = null;
  }

  /** Compares a state with the previous one and cues what started. */
  state(s) {
    const now = {
      limit: (s.safety.limits ?? []).length > 0 && s.safety.active,
      strain: ['warn', 'freeze'].includes(strainLevel(s.object)),
      freeze: (s.safety.freeze ?? []).length > 0,
      estop: s.safety.estop,
    };
    const was = this.prev;
    this.prev = now;
    if (!was || !this.enabled) return;
    if (now.freeze && !was.freeze) { this.rumble('freeze'); this.sound('freeze'); }
    else if (now.strain && !was.strain) this.rumble('strain');
    else if (now.limit && !was.limit) this.rumble('limit');
    if (now.estop && !was.estop) this.sound('estop');
  }

  /** The link went down. */
  linkLost() {
    if (this.enabled) this.sound('link');
  }

  rumble(cue) {
    if (!this.settings.haptics || !this.fresh(`rumble:${cue}`)) return;
    const actuator = activePad()?.vibrationActuator;
    if (!actuator || typeof actuator.playEffect !== 'function') return;
    try {
      const p = actuator.playEffect('dual-rumble', { startDelay: 0, ...RUMBLE[cue] });
      p?.catch?.(() => {});
    } catch { /* a pad that cannot rumble */ }
  }

  sound(cue) {
    if (!this.settings.sound || !this.fresh(`sound:${cue}`)) return;
    const ctx = this.audio;
    if (!ctx) return;
    if (ctx.state === 'suspended') ctx.resume().catch(() => {});
    let t = ctx.currentTime + 0.01;
    for (const [freq, dur] of TONES[cue]) {
      const osc = ctx.createOscillator();
      const gain = ctx.createGain();
      osc.type = 'square';
      osc.frequency.value = freq;
      gain.gain.setValueAtTime(0.08, t);
      gain.gain.exponentialRampToValueAtTime(0.001, t + dur);
      osc.connect(gain).connect(ctx.destination);
      osc.start(t);
      osc.stop(t + dur);
      t += dur + 0.03;
    }
  }

  fresh(key) {
    const t = performance.now();
    if (t - (this.last.get(key) ?? -Infinity) < REPEAT_MS) return false;
    this.last.set(key, t);
    return true;
  }
}
