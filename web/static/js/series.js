// series.js — the plot panel's data, no DOM: the channels a system's states are sampled into
// (named by part, `husky.arm x`, each with its unit), the presets that reproduce the paper's
// figure types from them, a bounded ring of samples (about five minutes of the 30 Hz `state`
// stream) that starts again when the controller's time goes backwards or jumps (a replay seek),
// and the CSV of a window. Units are the protocol's (README, Protocol: metres, radians, m/s,
// rad/s; the strain guard's thresholds from `hello.control.strain`); nothing here copies a rule
// of the server.

/** Samples kept: five minutes at the default 30 Hz broadcast. */
export const RING_SAMPLES = 9000;
/** A gap in `state.time` larger than this (or any step back) starts the buffer again, seconds. */
export const MAX_TIME_STEP_S = 1;
/** Time windows offered, seconds. */
export const WINDOWS_S = [10, 30, 60, 120];

const AXIS_NAMES = ['x', 'y', 'z'];
const VELOCITY_NAMES = [['forward', 'm/s'], ['lateral', 'm/s'], ['yaw rate', 'rad/s']];

const finite = (v) => (typeof v === 'number' && Number.isFinite(v) ? v : null);

/**
 * Roll, pitch and yaw (rad) of a unit quaternion [x, y, z, w], world-frame Z-Y-X, each with
 * atan2 of full components (DESIGN.md's erratum to the paper's Eqs. 6–8); pitch is clamped at ±π/2.
 */
export function eulerZYX(q) {
  if (!Array.isArray(q) || q.length !== 4 || !q.every(Number.isFinite)) return [null, null, null];
  const [x, y, z, w] = q;
  const roll = Math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y));
  const s = Math.max(-1, Math.min(1, 2 * (w * y - z * x)));
  const pitch = Math.asin(s);
  const yaw = Math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z));
  return [roll, pitch, yaw];
}

/**
 * The channels of a system (`hello.system`) with the strain guard's thresholds
 * (`hello.control.strain`, metres): `{key, label, unit, get(state)}`, `get` returning a number or
 * null. Robots are found in each state by id, so the order of `state.robots` does not matter.
 */
export function channelsFor(system, strain) {
  const out = [];
  const robot = (s, id) => s.robots?.find((r) => r.id === id);
  const arms = system.units.filter((u) => u.arm);
  const bases = system.units.filter((u) => u.base);
  for (const u of arms) {
    const id = u.arm.id;
    AXIS_NAMES.forEach((axis, i) => out.push({
      key: `${id}.ee.${axis}`, label: `${id} ${axis}`, unit: 'm', part: id,
      get: (s) => finite(robot(s, u.id)?.arm?.ee?.p?.[i]),
    }));
    out.push({ key: `${id}.reach`, label: `${id} reach margin`, unit: 'm', part: id, get: (s) => finite(robot(s, u.id)?.arm?.reach_margin) });
    out.push({ key: `${id}.stop`, label: `${id} stop margin`, unit: 'm', part: id, get: (s) => finite(robot(s, u.id)?.arm?.stop_margin) });
  }
  const first = bases[0];
  for (const u of bases) {
    const id = u.base.id;
    ['x', 'y'].forEach((axis, i) => out.push({
      key: `${id}.${axis}`, label: `${id} ${axis}`, unit: 'm', part: id,
      get: (s) => finite(robot(s, u.id)?.base?.pose?.p?.[i]),
    }));
    if (u !== first) {
      ['x', 'y'].forEach((axis, i) => out.push({
        key: `${id}.diff.${axis}`, label: `${id} − ${first.base.id} ${axis}`, unit: 'm', part: id, dashed: true,
        get: (s) => {
          const a = finite(robot(s, u.id)?.base?.pose?.p?.[i]);
          const b = finite(robot(s, first.id)?.base?.pose?.p?.[i]);
          return a === null || b === null ? null : a - b;
        },
      }));
    }
    VELOCITY_NAMES.forEach(([name, unit], i) => out.push({
      key: `${id}.vel.${i}`, label: `${id} ${name}`, unit, part: id,
      get: (s) => finite(robot(s, u.id)?.base?.velocity_estimate?.[i]),
    }));
    out.push({ key: `${id}.ferr.p`, label: `${id} formation error`, unit: 'm', part: id, get: (s) => finite(robot(s, u.id)?.base?.formation_error?.position) });
    out.push({ key: `${id}.ferr.h`, label: `${id} heading error`, unit: 'rad', part: id, dashed: true, get: (s) => finite(robot(s, u.id)?.base?.formation_error?.heading) });
  }
  if (arms.length >= 2) {
    ['roll', 'pitch', 'yaw'].forEach((name, i) => out.push({
      key: `object.${name}`, label: `object ${name}`, unit: 'rad', part: 'object',
      get: (s) => (s.object ? eulerZYX(s.object.q)[i] : null),
    }));
    out.push({ key: 'object.strain.measured', label: 'strain measured', unit: 'm', part: 'object', get: (s) => finite(s.object?.strain_measured) });
    out.push({ key: 'object.strain.simulated', label: 'strain simulated', unit: 'm', part: 'object', dashed: true, get: (s) => finite(s.object?.strain_simulated) });
    out.push({ key: 'strain.warn', label: 'strain warn threshold', unit: 'm', part: 'threshold', threshold: 'warn', get: () => strain.warn_m });
    out.push({ key: 'strain.freeze', label: 'strain freeze threshold', unit: 'm', part: 'threshold', threshold: 'freeze', get: () => strain.freeze_m });
  }
  out.push({ key: 'step_scale', label: 'step scale', unit: 'fraction', part: 'safety', get: (s) => finite(s.safety?.step_scale) });
  return out;
}

/** The presets, each the keys of its channels (`channels` from `channelsFor`). */
export const PRESETS = [
  { id: 'ee', name: 'EE position x/y/z', figure: 'Figures 9, 14, 15', keys: (c) => c.filter((k) => k.key.includes('.ee.')) },
  { id: 'bases', name: 'Bases and their difference', figure: 'Figure 13', keys: (c) => c.filter((k) => /\.base\.(diff\.)?[xy]$/.test(k.key)) },
  { id: 'object', name: 'Object roll / pitch / yaw', figure: 'Figures 7, 8', keys: (c) => c.filter((k) => /^object\.(roll|pitch|yaw)$/.test(k.key)) },
  { id: 'strain', name: 'Grasp strain', figure: 'strain guard', keys: (c) => c.filter((k) => k.key.startsWith('object.strain') || k.key.startsWith('strain.')) },
  { id: 'follower', name: 'Follower error', figure: 'Figure 13, closed loop', keys: (c) => c.filter((k) => k.key.includes('.ferr.')) },
  { id: 'reach', name: 'Reach margins', figure: 'limits', keys: (c) => c.filter((k) => /\.(reach|stop)$/.test(k.key)) },
  { id: 'step', name: 'Step scale', figure: 'limits', keys: (c) => c.filter((k) => k.key === 'step_scale') },
  { id: 'velocity', name: 'Base velocities', figure: 'bases', keys: (c) => c.filter((k) => k.key.includes('.vel.')) },
];

/** A bounded ring of samples: `time` and one value (or NaN for none) per channel. */
export class SampleRing {
  constructor(channels, capacity = RING_SAMPLES) {
    this.channels = channels;
    this.capacity = capacity;
    this.times = new Float64Array(capacity);
    this.values = channels.map(() => new Float64Array(capacity));
    this.start = 0;
    this.length = 0;
    /** Times the buffer started again (time went back or jumped). */
    this.restarts = 0;
  }

  clear() {
    this.start = 0;
    this.length = 0;
  }

  /** The newest sample's time, or null. */
  latest() { return this.length ? this.times[(this.start + this.length - 1) % this.capacity] : null; }

  /** The oldest sample's time, or null. */
  oldest() { return this.length ? this.times[this.start] : null; }

  /**
   * Adds one state. A state whose time is not after the newest (a repeat) is skipped; one more
   * than MAX_TIME_STEP_S after it, or before it, clears the buffer first. Returns whether it was
   * added.
   */
  push(state) {
    const t = state?.time;
    if (!Number.isFinite(t)) return false;
    const last = this.latest();
    if (last !== null) {
      if (t === last) return false;
      if (t < last || t - last > MAX_TIME_STEP_S) {
        this.clear();
        this.restarts += 1;
      }
    }
    let i;
    if (this.length < this.capacity) {
      i = (this.start + this.length) % this.capacity;
      this.length += 1;
    } else {
      i = this.start;
      this.start = (this.start + 1) % this.capacity;
    }
    this.times[i] = t;
    this.channels.forEach((c, k) => {
      const v = c.get(state);
      this.values[k][i] = v === null || v === undefined ? NaN : v;
    });
    return true;
  }

  /**
   * The samples with end − seconds ≤ time ≤ end (end: the newest when null), as uPlot data
   * for the channels at `indices`: `[times, ...values]`, null for a missing value.
   */
  window(seconds, indices, end = null) {
    const stop = end ?? this.latest();
    const xs = [];
    const ys = indices.map(() => []);
    if (stop === null) return [xs, ...ys];
    const from = stop - seconds;
    for (let n = 0; n < this.length; n += 1) {
      const i = (this.start + n) % this.capacity;
      const t = this.times[i];
      if (t < from) continue;
      if (t > stop) break;
      xs.push(t);
      indices.forEach((k, j) => {
        const v = this.values[k][i];
        ys[j].push(Number.isNaN(v) ? null : v);
      });
    }
    return [xs, ...ys];
  }
}

/** One CSV field: quoted when it holds a comma, a quote or a line break. */
function csvField(s) {
  return /[",\n\r]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s;
}

/**
 * The CSV of uPlot data `[times, ...values]` for `channels` (the shown series): a header row
 * with names and units (`time (s)`, `husky.arm x (m)`), then one row per sample; an empty field
 * for a missing value. Numbers as JavaScript prints them (round-trip exact).
 */
export function toCsv(data, channels) {
  const head = ['time (s)', ...channels.map((c) => `${c.label} (${c.unit})`)].map(csvField).join(',');
  const rows = [head];
  const [xs, ...ys] = data;
  for (let i = 0; i < xs.length; i += 1) {
    rows.push([xs[i], ...ys.map((y) => y[i])].map((v) => (v === null || v === undefined ? '' : String(v))).join(','));
  }
  return `${rows.join('\n')}\n`;
}
