// verdict.js — what the console is doing, in one word, decided in one place so the safety
// strip, the deadman button, the stale veil and the status panel never disagree: disconnected,
// stale, e-stop, frozen, limited (by what, how much of the step applies, which way frees it),
// strain warning, moving, enabled, ready, watching. Each verdict has a level — the colour it
// is drawn in everywhere: 'conn' (dark red), 'estop' (red), 'freeze' (orange), 'warn' (amber),
// 'ok' (green), 'idle' (grey).

import { limitMargin, num } from './ui.js';
import { rule } from './rules.js';

/** A length in millimetres with at most three significant digits ("6 mm", "0.001 mm"). */
export const mm = (m) => `${Number((m * 1000).toPrecision(3))} mm`;

/** What frees each kind of limit, in a few words. */
const FREES = {
  reach: 'ease off or reverse the direction that led here',
  speed: 'ask less speed (lower the speed scale)',
  angular_speed: 'turn slower',
  arm_lag: 'wait for the arm to catch up, or slow down',
  follower_sideways: 'turn less: a skid-steer follower cannot slide sideways',
  base_velocity: 'ask less speed',
  base_accel: 'it eases as the base gets up to speed (acceleration limit)',
  follower_speed: 'slow down: a follower cannot keep formation at this speed',
  follower_accel: 'accelerate more gently: a follower lags behind',
};

/** What a limit kind is called. */
export const limitName = (kind) => kind.replace(/_/g, ' ');

/** Which way frees a limit of `kind`. */
export const limitHint = (kind) => FREES[kind] ?? 'ease off';

/**
 * The limits acting, one per part and kind (the worst margin), in the server's order.
 * @param {object[]} limits `state.safety.limits`
 */
export function distinctLimits(limits) {
  const out = new Map();
  for (const l of limits ?? []) {
    const key = `${l.part}|${l.kind}`;
    const prev = out.get(key);
    if (!prev || l.margin < prev.margin) out.set(key, l);
  }
  return [...out.values()];
}

/** "husky.arm reach: 0.012 m outside — ease off …" */
export function limitText(l) {
  return `${l.part} ${limitName(l.kind)} ${limitMargin(l)} — ${limitHint(l.kind)}`;
}

/**
 * The strain level of an object: the server's guard verdict on the measured strain, or what
 * the shown strain (the simulator's where simulated) says against the same thresholds,
 * whichever is worse. 'none' without a held object.
 */
export function strainLevel(o) {
  if (!o?.held) return 'none';
  const warnAt = rule('control.strain.warn_m');
  const freezeAt = rule('control.strain.freeze_m');
  const shown = Number.isFinite(o.grasp_strain) ? o.grasp_strain : 0;
  const byShown = shown > freezeAt ? 'freeze' : shown > warnAt ? 'warn' : 'ok';
  const rank = { ok: 0, warn: 1, freeze: 2 };
  const server = rank[o.strain_level] !== undefined ? o.strain_level : 'ok';
  return rank[byShown] >= rank[server] ? byShown : server;
}

/** The strip's words for a strained grasp. */
export function strainText(o) {
  return `STRAIN — the grasp is ${mm(o.grasp_strain)} off its size (${o.strain_source}; warns at ${mm(rule('control.strain.warn_m'))}, freezes at ${mm(rule('control.strain.freeze_m'))}): ease off`;
}

/**
 * The console's state in one verdict.
 * @param {object} c
 * @param {object|null} c.state the latest state (possibly old)
 * @param {boolean} c.open the link is up
 * @param {number} c.age seconds since the latest state arrived
 * @param {boolean} c.operator this page operates
 * @returns {{kind:string, level:string, word:string, text:string}}
 */
export function verdict({ state: s, open, age, operator }) {
  if (!open) return { kind: 'disconnected', level: 'conn', word: 'NO LINK', text: 'CONNECTION LOST — the view shows the last state received, not the robots now' };
  if (!s) return { kind: 'stale', level: 'warn', word: 'NO DATA', text: 'Waiting for the first state…' };
  if (age > 1) return { kind: 'stale', level: 'warn', word: 'NO DATA', text: `STALE — no state from the server for ${num(age, 1)} s` };
  const sf = s.safety;
  if (sf.estop) return { kind: 'estop', level: 'estop', word: 'E-STOP', text: 'E-STOP LATCHED — all motion stopped' };
  const freeze = sf.freeze ?? [];
  if (freeze.length) return { kind: 'frozen', level: 'freeze', word: 'FROZEN', text: `FROZEN — ${freeze.map((f) => f.message).join(' · ')}` };
  const limits = distinctLimits(sf.limits);
  const scale = Number.isFinite(sf.step_scale) ? sf.step_scale : 1;
  const active = sf.active && sf.deadman;
  if (active && (limits.length || scale < 0.999)) {
    const parts = [];
    if (scale < 0.999) parts.push(`${Math.round(scale * 100)} % of the step applied`);
    if (limits.length) parts.push(`${limitText(limits[0])}${limits.length > 1 ? ` (+${limits.length - 1} more)` : ''}`);
    return { kind: 'limited', level: 'warn', word: 'LIMITED', text: `LIMITED — ${parts.join(' · ')}` };
  }
  const strain = strainLevel(s.object);
  if (strain === 'warn' || strain === 'freeze') return { kind: 'strain', level: 'warn', word: 'STRAIN', text: strainText(s.object) };
  if (active) {
    return s.motion?.active
      ? { kind: 'moving', level: 'ok', word: 'MOVING', text: 'ENABLED — moving' }
      : { kind: 'enabled', level: 'ok', word: 'ENABLED', text: 'ENABLED — sticks centred, nothing moves' };
  }
  if (!s.operator?.connected) return { kind: 'idle', level: 'idle', word: 'IDLE', text: 'No operator connected — bases stopped, arms holding' };
  return operator
    ? { kind: 'ready', level: 'idle', word: 'READY', text: 'Ready — hold the deadman (LB · Space · HOLD TO ENABLE) to move' }
    : { kind: 'watching', level: 'idle', word: 'WATCHING', text: 'Watching live — operator connected, deadman released' };
}
