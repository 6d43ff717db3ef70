// proximity.js — which mobile bases are closer to each other than a clearance: each base's
// footprint is the rectangle of its configured length and width (hello.system) at its streamed
// pose, and the gap between two is the shortest distance between their rectangles (0 when they
// overlap). The clearance is a setting of this browser (Settings → View), not of the server.

function corners(pose, size) {
  const [x, y] = pose.p;
  const [qx, qy, qz, qw] = pose.q;
  const yaw = Math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz));
  const c = Math.cos(yaw);
  const s = Math.sin(yaw);
  const hl = size[0] / 2;
  const hw = size[1] / 2;
  return [[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]].map(([a, b]) => [x + a * c - b * s, y + a * s + b * c]);
}

/** The closest points of segments ab and cd (2D), and their distance. */
function segments(a, b, c, d) {
  const closest = (p, u, v) => {
    const dx = v[0] - u[0];
    const dy = v[1] - u[1];
    const len = dx * dx + dy * dy;
    const t = len > 0 ? Math.max(0, Math.min(1, ((p[0] - u[0]) * dx + (p[1] - u[1]) * dy) / len)) : 0;
    return [u[0] + t * dx, u[1] + t * dy];
  };
  const cross = (o, p, q) => (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0]);
  const d1 = cross(a, b, c);
  const d2 = cross(a, b, d);
  const d3 = cross(c, d, a);
  const d4 = cross(c, d, b);
  if (((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0))) {
    const t = d3 / (d3 - d4);
    const p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
    return { gap: 0, p, q: p };
  }
  let best = null;
  for (const [p, q] of [[a, closest(a, c, d)], [b, closest(b, c, d)], [closest(c, a, b), c], [closest(d, a, b), d]]) {
    const gap = Math.hypot(p[0] - q[0], p[1] - q[1]);
    if (!best || gap < best.gap) best = { gap, p, q };
  }
  return best;
}

function inside(pt, rect) {
  let sign = 0;
  for (let i = 0; i < 4; i += 1) {
    const a = rect[i];
    const b = rect[(i + 1) % 4];
    const c = (b[0] - a[0]) * (pt[1] - a[1]) - (b[1] - a[1]) * (pt[0] - a[0]);
    if (c !== 0) {
      if (sign && Math.sign(c) !== sign) return false;
      sign = Math.sign(c);
    }
  }
  return true;
}

/** The gap between two footprints (0 when they overlap) and its closest points. */
export function footprintGap(ra, rb) {
  if (inside(ra[0], rb)) return { gap: 0, p: ra[0], q: ra[0] };
  if (inside(rb[0], ra)) return { gap: 0, p: rb[0], q: rb[0] };
  let best = null;
  for (let i = 0; i < 4; i += 1) {
    for (let j = 0; j < 4; j += 1) {
      const r = segments(ra[i], ra[(i + 1) % 4], rb[j], rb[(j + 1) % 4]);
      if (!best || r.gap < best.gap) best = r;
    }
  }
  return best;
}

/**
 * Pairs of bases closer than `clearance`: `[{a, b, gap, p, q}]` (part ids, metres, the closest
 * points [x, y]), from `hello.system` sizes and the state's poses (a base without a pose is
 * left out).
 */
export function closeBases(system, state, clearance) {
  if (!system || !state || !(clearance > 0)) return [];
  const poses = new Map(state.robots.map((r) => [r.id, r.base?.pose ?? null]));
  const rects = [];
  for (const u of system.units) {
    const pose = poses.get(u.id);
    if (u.base && pose) rects.push({ id: u.base.id, rect: corners(pose, u.base.size) });
  }
  const out = [];
  for (let i = 0; i < rects.length; i += 1) {
    for (let j = i + 1; j < rects.length; j += 1) {
      const r = footprintGap(rects[i].rect, rects[j].rect);
      if (r.gap < clearance) out.push({ a: rects[i].id, b: rects[j].id, ...r });
    }
  }
  return out;
}
