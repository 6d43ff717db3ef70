// rules.js — what the server's `hello` says the console must follow, so that no module copies a
// rule of the server: each mode group's traits (`hello.groups`: what it targets, whether the first
// base leads, whether the arms hold one object, what the object and the sticks do) and the
// settings in `hello.control` and `hello.server` (watchdog, command rate, strain thresholds).
// No DOM: the link worker reads it too. A field the hello lacks is a bug on one side or the
// other: it is logged once as a console warning and a conservative value stands in.

/** Stand-ins for missing settings, each the careful choice. */
const CONSERVATIVE = {
  // Shorter than the server's default: a stalled page's input is zeroed sooner.
  'control.watchdog_s': 0.1,
  // The protocol's default rate, which the server's default message limit allows twice over.
  'server.command_rate_hz': 50,
  // Zero: any strain is shown as beyond both thresholds rather than as fine.
  'control.strain.warn_m': 0,
  'control.strain.freeze_m': 0,
};

/** Traits of a group the hello does not describe (or a trait it leaves out): one part, nothing held. */
const UNKNOWN_GROUP = {
  name: '', count: 0, targets: 'part', min_targets: 1, max_targets: 0, leader: false,
  moves_bases: 'no', cooperative: false, object: 'none', stick: 'target',
};

const warned = new Set();

/** Logs `message` as a console warning, once per `key`. */
export function warnOnce(key, message) {
  if (warned.has(key)) return;
  warned.add(key);
  console.warn(`coop-teleop: ${message}`);
}

/** The setting at `path` (one of CONSERVATIVE's, e.g. 'control.watchdog_s') of `hello`. */
export function field(hello, path) {
  const conservative = CONSERVATIVE[path];
  const v = path.split('.').reduce((o, k) => o?.[k], hello);
  if (typeof v === typeof conservative) return v;
  warnOnce(path, `hello.${path} is missing: using ${conservative}`);
  return conservative;
}

let current = null;
let groups = new Map();

/** Takes the rules of a new `hello`. */
export function setHello(hello) {
  current = hello;
  if (!Array.isArray(hello.groups)) warnOnce('groups', 'hello.groups is missing: every group is treated as one part, nothing held');
  groups = new Map((hello.groups ?? []).map((g) => [g.group, complete(g)]));
}

function complete(g) {
  const out = { ...g };
  for (const [k, v] of Object.entries(UNKNOWN_GROUP)) {
    if (typeof g[k] === typeof v) continue;
    warnOnce(`groups.${g.group}.${k}`, `hello.groups has no ${k} for group ${g.group}: using ${JSON.stringify(v)}`);
    out[k] = v;
  }
  return out;
}

/** Whether a hello has come (before, there are no rules to read). */
export function hasHello() { return current !== null; }

/** A setting of the current hello (see `field`). */
export function rule(path) { return field(current, path); }

/** The traits of mode group `group`, as the hello states them. */
export function traitsOf(group) {
  const g = groups.get(group);
  if (g) return g;
  warnOnce(`group ${group}`, `hello.groups does not describe group ${group}: treated as one part, nothing held`);
  return { ...UNKNOWN_GROUP, group };
}

/** Every group the hello describes, in its order. */
export function allGroups() { return [...groups.values()]; }

/** Whether a group's targets are a set picked one by one (arms or bases), not a single part. */
export function takesSet(traits) { return traits.targets === 'arms' || traits.targets === 'bases'; }
