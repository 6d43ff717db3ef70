// browser.mjs — end-to-end checks of the web console in headless Chromium (playwright-core),
// against running servers:
//   node web/tests/browser.mjs <base-url> <operator-token> <artifact-dir> <tuned-url> <tuned-json> <mortal-url> <mortal-pid> <record-dir>
// Run by `cargo test --test browser` (tests/browser.rs), which starts the real server binary
// three times: on its default config, recording into <record-dir> when asked; (<tuned-url>, same token) on one whose watchdog, command
// rate and strain thresholds differ from the defaults (<tuned-json>: {watchdog_s,
// command_rate_hz, warn_m, freeze_m}), where the page must follow its hello rather than the
// defaults; and (<mortal-url>) one this script kills (SIGKILL to <mortal-pid>) to see the page
// show that its server is gone. The plot and event panel and the record toggle are checked by
// panel.mjs (also at every layout, open and closed). Layouts are checked at 1920×1080, 1280×720, 1024×768 (touch)
// and 390×844 (touch), each kept as a screenshot.
// The gamepad is emulated by an init script (headless Chromium has none); the on-screen stick is
// dragged with the mouse and with two touch points; state is read from the page's own stream
// and from raw WebSockets. Exits non-zero with a message naming the failed check.

import { writeFileSync } from 'node:fs';
import { join } from 'node:path';
import { inflateSync } from 'node:zlib';
import { Harness, dist, sleep } from './harness.mjs';
import { panelChecks, panelLayout } from './panel.mjs';

const h = new Harness('web/tests/browser.mjs', ['base-url', 'operator-token', 'artifact-dir', 'tuned-url', 'tuned-json', 'mortal-url', 'mortal-pid', 'record-dir']);
const [base, token, artifactDir, tunedBase, tunedJson, mortalBase, mortalPid, recordDir] = h.args;
const artifacts = h.artifacts(artifactDir);
const tuned = JSON.parse(tunedJson);
const { log, check, until } = h;

// --- an emulated standard gamepad (17 buttons, 4 axes), controlled through window.__pad
function gamepadInit() {
  const pad = {
    id: 'Emulated standard gamepad (coop-teleop test)', index: 0, connected: true, mapping: 'standard',
    axes: [0, 0, 0, 0], buttons: Array.from({ length: 17 }, () => ({ pressed: false, touched: false, value: 0 })),
    timestamp: 0,
    // An emulated rumble motor: it records every effect asked of it.
    vibrationActuator: {
      type: 'dual-rumble', effects: [],
      playEffect(type, params) { this.effects.push({ type, ...params }); return Promise.resolve('complete'); },
      reset() { return Promise.resolve('complete'); },
    },
  };
  let present = true;
  Object.defineProperty(Navigator.prototype, 'getGamepads', {
    configurable: true,
    value() { return present ? [pad, null, null, null] : [null, null, null, null]; },
  });
  const announce = (type) => {
    const ev = new Event(type);
    Object.defineProperty(ev, 'gamepad', { value: pad });
    window.dispatchEvent(ev);
  };
  window.__pad = {
    axis(i, v) { pad.axes[i] = v; pad.timestamp = performance.now(); },
    button(i, on) { pad.buttons[i] = { pressed: on, touched: on, value: on ? 1 : 0 }; pad.timestamp = performance.now(); },
    get effects() { return pad.vibrationActuator.effects; },
    disconnect() { present = false; pad.connected = false; announce('gamepaddisconnected'); },
    connect() { present = true; pad.connected = true; announce('gamepadconnected'); },
  };
  window.addEventListener('load', () => announce('gamepadconnected'));
}

// --- PNG decoding (8-bit RGB/RGBA, as Chromium writes them) for the "not blank" check
function decodePng(buf) {
  let off = 8;
  let width = 0; let height = 0; let colourType = 0; let depth = 0;
  const idat = [];
  while (off < buf.length) {
    const len = buf.readUInt32BE(off);
    const type = buf.toString('latin1', off + 4, off + 8);
    const data = buf.subarray(off + 8, off + 8 + len);
    if (type === 'IHDR') { width = data.readUInt32BE(0); height = data.readUInt32BE(4); depth = data[8]; colourType = data[9]; }
    if (type === 'IDAT') idat.push(data);
    if (type === 'IEND') break;
    off += 12 + len;
  }
  if (depth !== 8 || (colourType !== 2 && colourType !== 6)) throw new Error(`unsupported PNG (depth ${depth}, colour type ${colourType})`);
  const bpp = colourType === 6 ? 4 : 3;
  const raw = inflateSync(Buffer.concat(idat));
  const stride = width * bpp;
  const out = Buffer.alloc(height * stride);
  for (let y = 0; y < height; y += 1) {
    const f = raw[y * (stride + 1)];
    const src = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    const row = out.subarray(y * stride, (y + 1) * stride);
    const prev = y ? out.subarray((y - 1) * stride, y * stride) : Buffer.alloc(stride);
    for (let x = 0; x < stride; x += 1) {
      const a = x >= bpp ? row[x - bpp] : 0;
      const b = prev[x];
      const c = x >= bpp ? prev[x - bpp] : 0;
      let v = src[x];
      if (f === 1) v += a;
      else if (f === 2) v += b;
      else if (f === 3) v += (a + b) >> 1;
      else if (f === 4) { const p = a + b - c; const pa = Math.abs(p - a); const pb = Math.abs(p - b); const pc = Math.abs(p - c); v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c; }
      row[x] = v & 0xff;
    }
  }
  return { width, height, bpp, data: out };
}

function imageStats(img) {
  let sum = 0; let sum2 = 0; const colours = new Set(); const n = img.width * img.height;
  for (let i = 0; i < img.data.length; i += img.bpp) {
    const l = 0.299 * img.data[i] + 0.587 * img.data[i + 1] + 0.114 * img.data[i + 2];
    sum += l; sum2 += l * l;
    if (colours.size < 10000) colours.add((img.data[i] << 16) | (img.data[i + 1] << 8) | img.data[i + 2]);
  }
  const mean = sum / n;
  return { mean, variance: sum2 / n - mean * mean, colours: colours.size };
}

// --- page helpers
const S = (page) => page.evaluate(() => window.coopTeleop?.state ?? null);
const text = (page, sel) => page.$eval(sel, (n) => n.textContent.trim());
async function tap(page, i, ms = 120) {
  await page.evaluate((b) => window.__pad.button(b, true), i);
  await sleep(ms);
  await page.evaluate((b) => window.__pad.button(b, false), i);
  await sleep(60);
}
const robot = (s, id) => s.robots.find((r) => r.id === id);
/**
 * Commands per second reaching the server over about `ms`: the latest command's sequence number
 * against the controller's time, both from one state (so a page slow to take states does not
 * skew it).
 */
async function commandRate(page, ms = 2000) {
  const sample = () => page.evaluate(() => { const s = window.coopTeleop.state; return [s.time, s.operator.command_seq]; });
  const c0 = await sample();
  await sleep(ms);
  const c1 = await sample();
  return (c1[1] - c0[1]) / (c1[0] - c0[0]);
}
/** Opens the operator page of the server at `url` in `ctx` and waits until it operates. */
async function operate(ctx, url, name, takeover = false) {
  const page = await ctx.newPage();
  watchConsole(page, name);
  await page.goto(`${url}/?token=${encodeURIComponent(token)}${takeover ? '&takeover=1' : ''}`);
  await until(page, () => window.coopTeleop?.role === 'operator' && window.coopTeleop.state && window.coopTeleop.conn.status === 'open', null, `the ${name} page to connect as operator`);
  return page;
}

const consoleErrors = [];
function watchConsole(page, name) {
  page.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(`${name}: console error: ${m.text()}`); });
  page.on('pageerror', (e) => consoleErrors.push(`${name}: page error: ${e.message}`));
}

/**
 * The console whose hello differs from the defaults: the page's commands go out at its
 * command rate, the help and the Safety panel state its watchdog, a fraction limit reads as a
 * percentage of the limit, and the grasp strain is coloured by its strain thresholds.
 */
/** The gripper button (over the 3D view) opens and closes the targeted arm's gripper; the state and the view follow. */
async function gripperDeck(page) {
  h.step = 'grippers: the deck button, the state and the jaws drawn';
  await page.keyboard.press('Digit1');
  await until(page, () => window.coopTeleop.state.mode.group === 1 && window.coopTeleop.state.mode.targets.join() === 'husky.arm', null, 'group 1 on husky.arm');
  const sel = '#gripper-buttons button[data-arm="husky.arm"]';
  await until(page, (q) => !!document.querySelector(q), sel, 'a gripper button for husky.arm (over the view)');
  const g = () => page.evaluate(() => window.coopTeleop.state.robots[0].arm.gripper);
  check((await g()).state === 'closed', 'husky.arm\'s gripper starts closed (sim-paper)');
  const box = await page.$eval(sel, (n) => { const r = n.getBoundingClientRect(); return [r.width, r.height]; });
  check(box[0] >= 44 && box[1] >= 44, `the gripper button is a 44 px touch target (${box.join(' × ')})`);
  const closedGap = await page.evaluate(() => window.coopTeleop.world.jaws('husky.arm').gap);
  await page.click(sel);
  await until(page, () => window.coopTeleop.state.robots[0].arm.gripper.state === 'open', null, 'the gripper open in the state');
  check((await g()).commanded === 'open', 'the state shows the open command');
  await until(page, () => { const j = window.coopTeleop.world.jaws('husky.arm'); return j?.visible && j.state === 'open'; }, null, 'the view to draw the jaws open');
  const openGap = await page.evaluate(() => window.coopTeleop.world.jaws('husky.arm').gap);
  check(openGap > closedGap, `the jaws are drawn wider open (${openGap} m) than closed (${closedGap} m)`);
  await until(page, (q) => /Grip husky/.test(document.querySelector(q)?.textContent ?? ''), sel, 'the button to offer closing');
  await page.click(sel);
  await until(page, () => window.coopTeleop.state.robots[0].arm.gripper.state === 'closed', null, 'the gripper closed again in the state');
  await until(page, () => window.coopTeleop.world.jaws('husky.arm').state === 'closed', null, 'the view to draw the jaws closed');
  check(/closed/.test(await text(page, '.gripper-state[data-arm="husky.arm"]')), 'the side panel says closed');
  log(`grippers: deck button ${box.join(' × ')} px; husky.arm opened and closed, jaws ${closedGap} → ${openGap} m`);
}

async function tunedChecks() {
  const ctx = await browser.newContext({ viewport: { width: 1280, height: 860 } });
  h.step = 'tuned console: load and connect';
  const page = await operate(ctx, tunedBase, 'tuned operator');
  const hello = await page.evaluate(() => window.coopTeleop.hello);
  const said = { watchdog_s: hello.control.watchdog_s, command_rate_hz: hello.server.command_rate_hz, warn_m: hello.control.strain.warn_m, freeze_m: hello.control.strain.freeze_m };
  check(Object.entries(tuned).every(([k, v]) => said[k] === v), `its hello carries the tuned settings ${tunedJson} (got ${JSON.stringify(said)})`);
  await tunedRate(page);
  await tunedWatchdog(page);
  await tunedFractionLimit(page);
  await tunedStrain(page);
  await ctx.close();
}

async function tunedRate(page) {
  h.step = 'tuned console: commands at its command rate';
  const rate = tuned.command_rate_hz;
  const hz = await commandRate(page);
  check(hz > 0.8 * rate && hz < 1.2 * rate, `commands reach the server at about ${rate} Hz (measured ${hz.toFixed(1)} Hz)`);
  await until(page, (r) => document.querySelector('#st-rate').textContent.endsWith(`/ ${r} Hz`), rate, `the Input panel to compare the rate sent with ${rate} Hz`);
  log(`tuned console: commands at ${hz.toFixed(1)} Hz (hello: ${rate} Hz)`);
}

async function tunedWatchdog(page) {
  h.step = 'tuned console: the watchdog in the help and the Safety panel';
  const w = tuned.watchdog_s;
  await until(page, (t) => document.querySelector('#st-watchdog').textContent === `ok (limit ${t} s)`, w, `the Watchdog row to say ok (limit ${w} s)`);
  await page.keyboard.press('KeyH');
  await until(page, (t) => !document.querySelector('#help').hidden && document.querySelector('#help').textContent.includes(`Commands older than ${t} s count as zero`), w, `the help to say commands older than ${w} s count as zero`);
  await page.keyboard.press('KeyH');
  log(`tuned console: help and Safety panel state the ${w} s watchdog`);
}

async function tunedFractionLimit(page) {
  h.step = 'tuned console: a fraction limit as a percentage of the limit';
  // Every state with a fraction limit, with the Safety panel's limit lines as that state drew them.
  await page.evaluate(() => {
    window.__fractionLimits = [];
    window.coopTeleop.conn.addEventListener('state', (e) => {
      const fractions = e.detail.safety.limits.filter((l) => l.unit === 'fraction');
      if (fractions.length) {
        window.__fractionLimits.push({
          fractions, scale: e.detail.safety.step_scale, shown: document.querySelector('#st-limits').textContent,
          strip: document.querySelector('#alerts').textContent, limited: !!document.querySelector('#alerts [data-kind="limited"]'),
        });
      }
    });
  });
  await page.keyboard.press('Digit1');
  await until(page, () => window.coopTeleop.state.mode.group === 1, null, 'group 1');
  await page.click('.part-chip[data-part="husky.base"]');
  await until(page, () => window.coopTeleop.state.mode.targets.join() === 'husky.base', null, 'group 1 on husky.base');
  await page.keyboard.down('Space');
  await page.keyboard.down('KeyW'); // full stick forward from rest: the base's acceleration limit acts
  await until(page, () => window.__fractionLimits.length > 0, null, 'a base_accel (fraction) limit while husky.base starts at full stick');
  await page.keyboard.up('KeyW');
  await page.keyboard.up('Space');
  const records = await page.evaluate(() => window.__fractionLimits);
  for (const { fractions, shown } of records) {
    for (const l of fractions) {
      // Up to twice the limit as a percentage of it, beyond as how many times the limit was asked.
      const margin = l.margin < -1 ? `asked ${Math.round(1 - l.margin)}× the limit` : `[−-]?\\d+ % of the limit`;
      const line = new RegExp(`${l.part} ${l.kind.replace(/_/g, ' ')} · ${margin}`);
      check(line.test(shown), `the ${l.kind} limit (margin ${l.margin} of the limit) reads "${margin}", not a bare number (shown: "${shown}")`);
    }
  }
  const limited = records.filter((r) => r.limited);
  check(limited.length > 0 && limited.every((r) => /LIMITED — (\d+ % of the step applied · )?husky\.base /.test(r.strip)),
    `the strip reads LIMITED with the step applied and the limit while it acts (strips: ${JSON.stringify(records.slice(0, 3).map((r) => r.strip))})`);
  check(!records.some((r) => /ENABLED — moving/.test(r.strip)), 'the strip never claims "ENABLED — moving" while a limit acts');
  log(`tuned console: husky.base at full stick from rest, Safety panel: "${records[0].shown}"; strip: "${limited[0].strip}"`);
}

async function tunedStrain(page) {
  h.step = 'tuned console: grasp strain against its thresholds';
  await until(page, () => window.coopTeleop.state.robots.every((r) => !r.base || r.base.cmd.every((v) => v === 0)), null, 'the bases to stop');
  await page.keyboard.press('Digit4');
  await until(page, () => window.coopTeleop.state.mode.group === 4 && window.coopTeleop.state.object?.held, null, 'group 4 holding the object');
  await page.keyboard.down('Space');
  await page.keyboard.down('KeyW');
  await sleep(500);
  await page.keyboard.up('KeyW');
  await page.keyboard.up('Space');
  // Between the tuned warn_m and the 2 mm an old UI coloured amber from: amber only from hello.
  await until(page, (t) => {
    const o = window.coopTeleop.state.object;
    return o.held && o.grasp_strain > t.warn_m && o.grasp_strain < 0.002 && document.querySelector('#st-strain').dataset.level === 'warn';
  }, tuned, `the grasp strain row to be amber above warn_m = ${tuned.warn_m} m`);
  await until(page, () => /STRAIN — the grasp is/.test(document.querySelector('#alerts [data-kind="strain"]')?.textContent ?? ''), null, 'the strip to read STRAIN above warn_m');
  const guard = await text(page, '#st-guard');
  const mm = (m) => `${Number((m * 1000).toPrecision(3))} mm`;
  check(guard.includes(mm(tuned.warn_m)) && guard.includes(mm(tuned.freeze_m)), `the Strain guard row states both thresholds (shown: "${guard}")`);
  log(`tuned console: strain ${(await text(page, '#st-strain'))} amber; guard "${guard}"; strip "${await text(page, '#alerts')}"`);
}

/** Sizes a lab uses: a big screen, a laptop, a tablet and a phone (the last two by touch). */
const LAYOUTS = [
  { width: 1920, height: 1080, touch: false, view: 0.45 },
  { width: 1280, height: 720, touch: false, view: 0.45 },
  { width: 1024, height: 768, touch: true, view: 0.5 },
  { width: 390, height: 844, touch: true, view: 0 },
];

/**
 * Each layout, operating: no horizontal overflow; the deadman, both sticks and the e-stop
 * inside the viewport; the 3D view's share of the height; on touch layouts every control of
 * the deck and the top bar at least 44 px each way. A screenshot of each is kept.
 */
async function layoutChecks() {
  for (const L of LAYOUTS) {
    h.step = `layout ${L.width}×${L.height}`;
    const ctx = await browser.newContext({ viewport: { width: L.width, height: L.height }, hasTouch: L.touch, isMobile: L.touch && L.width < 600 });
    const page = await operate(ctx, base, `operator ${L.width}×${L.height}`, true);
    await sleep(500);
    const m = await page.evaluate(() => {
      const box = (sel) => { const n = document.querySelector(sel); if (!n) return null; const r = n.getBoundingClientRect(); return { x: r.x, y: r.y, w: r.width, h: r.height }; };
      const small = [...document.querySelectorAll('#deck button, #deck .stick-base, #topbar button, #view-tools button')]
        .filter((n) => n.offsetParent !== null)
        .map((n) => { const r = n.getBoundingClientRect(); return { id: n.id || n.textContent.trim().slice(0, 16), w: Math.round(r.width), h: Math.round(r.height) }; })
        .filter((r) => r.w < 44 || r.h < 44);
      return {
        inner: [innerWidth, innerHeight], scroll: [document.documentElement.scrollWidth, document.documentElement.scrollHeight],
        boxes: Object.fromEntries(['#btn-deadman', '#stick-left .stick-base', '#stick-right .stick-base', '#btn-estop', '#mode-group'].map((sel) => [sel, box(sel)])),
        view: box('#view'), small,
      };
    });
    const [iw, ih] = m.inner;
    check(m.scroll[0] <= iw && m.scroll[1] <= ih, `no overflow (page ${m.scroll.join('×')} in ${iw}×${ih})`);
    for (const [sel, b] of Object.entries(m.boxes)) {
      check(b && b.w > 0 && b.x >= 0 && b.y >= 0 && b.x + b.w <= iw + 0.5 && b.y + b.h <= ih + 0.5, `${sel} inside the viewport (${JSON.stringify(b)})`);
    }
    check(m.view.h >= L.view * ih, `the 3D view keeps at least ${L.view * 100} % of the height (${Math.round(m.view.h)} of ${ih} px)`);
    if (L.touch) check(m.small.length === 0, `touch targets of at least 44 px (smaller: ${JSON.stringify(m.small)})`);
    await page.screenshot({ path: join(artifacts, `layout-${L.width}x${L.height}.png`) });
    await panelLayout(page, L, harness());
    log(`${L.width}×${L.height}: no overflow; deadman, sticks, e-stop on screen; view ${Math.round(m.view.h)} px (${Math.round((100 * m.view.h) / ih)} %)${L.touch ? '; touch targets ≥ 44 px' : ''}; the same with the plot and event panel open`);
    await ctx.close();
  }
  h.step = 'observer at phone size';
  const ctx = await browser.newContext({ viewport: { width: 390, height: 844 }, hasTouch: true, isMobile: true });
  const page = await ctx.newPage();
  watchConsole(page, 'phone observer');
  await page.goto(`${base}/`);
  await until(page, () => window.coopTeleop?.role === 'observer' && window.coopTeleop.state, null, 'the phone observer to connect');
  const ob = await page.evaluate(() => { const r = document.querySelector('#btn-observer-estop').getBoundingClientRect(); return { r: [r.x, r.y, r.width, r.height], sw: document.documentElement.scrollWidth }; });
  check(ob.sw <= 390 && ob.r[0] >= 0 && ob.r[0] + ob.r[2] <= 390 && ob.r[3] >= 44, `the observer's stop button on screen, 44 px tall, no overflow (${JSON.stringify(ob)})`);
  await page.screenshot({ path: join(artifacts, 'layout-390x844-observer.png') });
  await page.click('#dock-tab-plots');
  await until(page, () => window.coopTeleop.dock.plots.u?.data[0].length > 0, null, 'the phone observer\'s plot to draw');
  const obOpen = await page.evaluate(() => { const n = document.querySelector('#btn-observer-estop'); const r = n.getBoundingClientRect(); const at = document.elementFromPoint(r.x + r.width / 2, r.y + r.height / 2); return { clear: at === n || n.contains(at), sw: document.documentElement.scrollWidth }; });
  check(obOpen.clear && obOpen.sw <= 390, `with the plot panel open the observer's stop button stays uncovered, no overflow (${JSON.stringify(obOpen)})`);
  await ctx.close();
  log('phone observer: stop button on screen');
}

/** What panel.mjs needs of this script. */
function harness() {
  return { browser, base, token, recordDir, artifacts, check, until, log, setStep: (s) => { h.step = s; }, sleep, operate, watchConsole };
}

/** A cold load (empty cache) of the console, every byte on the wire counted. */
async function coldLoad() {
  h.step = 'cold load under 800 KB on the wire';
  const ctx = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  const sizes = [];
  ctx.on('requestfinished', (req) => sizes.push(req.sizes().then((z) => ({ url: req.url(), bytes: z.responseBodySize + z.responseHeadersSize, enc: null })).catch(() => null)));
  const page = await ctx.newPage();
  watchConsole(page, 'cold load');
  const gz = [];
  page.on('response', (r) => { if (/three\.core\.js/.test(r.url())) gz.push(r.headers()['content-encoding'] ?? 'none', r.headers()['cache-control'] ?? ''); });
  await page.goto(`${base}/`);
  await until(page, () => window.coopTeleop?.state && window.coopTeleop.world.fitted, null, 'the page to load and draw');
  await sleep(500);
  const all = (await Promise.all(sizes)).filter(Boolean);
  const total = all.reduce((a, r) => a + r.bytes, 0);
  check(all.some((r) => /three\.core\.js/.test(r.url)) && all.some((r) => /link\.worker\.js/.test(r.url)), `the count covers three.js and the worker (${all.map((r) => r.url).join(', ')})`);
  check(gz[0] === 'gzip' && /immutable/.test(gz[1]), `three.core.js comes gzip-compressed and immutable under its hashed path (${gz.join(', ')})`);
  check(total < 800 * 1024, `a cold load under 800 KB (${(total / 1024).toFixed(0)} KB in ${all.length} responses)`);
  await ctx.close();
  log(`cold load: ${(total / 1024).toFixed(0)} KB on the wire in ${all.length} responses (three.js gzip, immutable)`);
}

/** The server dies: the view is veiled (pixels), the panel marked stale, nothing claims enabled. */
async function staleVeil() {
  h.step = 'the server dies: the view is visibly stale';
  const ctx = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  const page = await ctx.newPage();
  page.on('pageerror', (e) => consoleErrors.push(`mortal operator: page error: ${e.message}`));
  await page.goto(`${mortalBase}/?token=${encodeURIComponent(token)}`);
  await until(page, () => window.coopTeleop?.role === 'operator' && window.coopTeleop.state && window.coopTeleop.world.fitted, null, 'the page to operate the mortal server');
  await sleep(400);
  const redness = async () => {
    const img = decodePng(await (await page.$('#view')).screenshot());
    let r = 0; let b = 0; const n = img.width * img.height;
    for (let i = 0; i < img.data.length; i += img.bpp) { r += img.data[i]; b += img.data[i + 2]; }
    return { r: r / n, b: b / n, img };
  };
  const before = await redness();
  process.kill(Number(mortalPid), 'SIGKILL');
  await until(page, () => document.body.classList.contains('stale') && window.coopTeleop.conn.status !== 'open', null, 'the page to see the server gone');
  await sleep(300);
  const after = await redness();
  // The veil's dark red stripes over the navy scene: most pixels change, and all shift to red.
  let changed = 0;
  const a = before.img.data; const z = after.img.data;
  for (let i = 0; i < Math.min(a.length, z.length); i += before.img.bpp) {
    if (Math.abs(a[i] - z[i]) > 8 || Math.abs(a[i + 1] - z[i + 1]) > 8 || Math.abs(a[i + 2] - z[i + 2]) > 8) changed += 1;
  }
  const share = changed / (before.img.width * before.img.height);
  const shift = (after.r - after.b) - (before.r - before.b);
  check(share > 0.5 && shift > 8, `the veil is drawn over the 3D view (${(share * 100).toFixed(0)} % of its pixels changed; red − blue moved by ${shift.toFixed(0)}: before ${before.r.toFixed(0)}/${before.b.toFixed(0)}, after ${after.r.toFixed(0)}/${after.b.toFixed(0)})`);
  const shown = await page.evaluate(() => ({
    strip: document.querySelector('#alerts').textContent, deadman: document.querySelector('#btn-deadman').textContent,
    side: getComputedStyle(document.querySelector('#side')).opacity, veil: document.querySelector('.stale-veil').textContent,
  }));
  check(/CONNECTION LOST/.test(shown.strip) && !/ENABLED|No operator/.test(shown.strip), `the strip says the link is lost and claims nothing else (${shown.strip})`);
  check(/NO LINK/.test(shown.deadman) && Number(shown.side) < 0.6 && /NO LIVE DATA/.test(shown.veil), `deadman "NO LINK", the panel dimmed, the veil says NO LIVE DATA (${JSON.stringify(shown)})`);
  await page.screenshot({ path: join(artifacts, 'stale-veil.png') });
  await ctx.close();
  log(`server killed: veil on top (${(share * 100).toFixed(0)} % of the view's pixels changed), "${shown.veil}", deadman "${shown.deadman.trim()}"`);
}

/** The Chromium of this run (the checks above open their own contexts in it). */
let browser;
await h.run(async (b) => {
  browser = b;
  const opCtx = await browser.newContext({ viewport: { width: 1280, height: 860 }, hasTouch: true });
  await opCtx.addInitScript(gamepadInit);

  h.step = 'load and connect';
  const op = await operate(opCtx, base, 'operator');
  check((await text(op, '#role-badge')) === 'OPERATOR', 'role badge says OPERATOR');
  check(!(await op.evaluate(() => location.search)).includes('token'), 'the token is removed from the address bar');
  await until(op, () => /ms/.test(document.querySelector('#st-latency')?.textContent ?? ''), null, 'a ping/pong round trip');
  check((await text(op, '#st-conn')) === 'connected', 'status says connected');
  await until(op, () => !!window.coopTeleop.input.padId, null, 'the emulated gamepad to be seen');
  log(`connected as operator; ${await text(op, '#st-latency')} round trip`);
  await gripperDeck(op);

  h.step = 'canvas renders';
  await sleep(400);
  const canvas = await op.$('#view-canvas');
  const png = decodePng(await canvas.screenshot());
  const stats = imageStats(png);
  const sample = await op.evaluate(() => window.coopTeleop.view.samplePixels());
  check(stats.variance > 40 && stats.colours > 50, `the canvas screenshot is not blank (variance ${stats.variance.toFixed(1)}, ${stats.colours} colours)`);
  check(sample.variance > 40 && sample.distinct > 20, `the WebGL frame read back is not blank (variance ${sample.variance.toFixed(1)})`);
  log(`canvas ${png.width}×${png.height}: luminance variance ${stats.variance.toFixed(0)}, ${stats.colours} colours`);

  h.step = 'steady command rate';
  const hz = await commandRate(op);
  check(hz > 40 && hz < 60, `commands reach the server at about 50 Hz (measured ${hz.toFixed(1)} Hz)`);
  log(`commands at ${hz.toFixed(1)} Hz (server-side sequence numbers)`);

  h.step = 'cycle buttons change the displayed mode';
  await op.keyboard.press('Digit1');
  await until(op, () => document.querySelector('#mode-group').textContent === '1', null, 'group 1');
  const before = await text(op, '#mode-name');
  await tap(op, 3); // Y: cycle group
  await until(op, () => document.querySelector('#mode-group').textContent === '2', null, 'the banner to show group 2 after Y');
  check((await text(op, '#mode-name')) !== before, 'the mode name changed');
  check((await text(op, '.group-chip.current .chip-num')) === '2', 'the group strip highlights group 2');
  const pos2 = await text(op, '#mode-position');
  await op.click('#btn-cycle-target');
  await until(op, (p) => document.querySelector('#mode-position').textContent !== p, pos2, 'the on-screen Target ⟳ to change the mode position');
  await op.click('#btn-cycle-group');
  await until(op, () => document.querySelector('#mode-group').textContent === '3', null, 'the on-screen Group ⟳ to show group 3');
  await op.keyboard.press('KeyG');
  await until(op, () => document.querySelector('#mode-group').textContent === '4', null, 'the keyboard G to show group 4');
  check(/Bimanual/.test(await text(op, '#mode-name')), 'group 4 is shown with the paper\'s name');
  check((await op.$$('.group-chip')).length === 6, 'six groups are listed');
  log(`cycling: gamepad Y, on-screen Group/Target, key G → ${await text(op, '#mode-name')}`);

  h.step = 'gamepad moves the object in group 4';
  await op.click('#btn-reach');
  const s0 = await S(op);
  await op.evaluate(() => window.__pad.axis(1, -1)); // left stick up: +x, deadman not held
  await sleep(500);
  const s0b = await S(op);
  check(!s0b.safety.deadman, 'no deadman while LB is up');
  check(dist(s0.object.center, s0b.object.center) < 1e-4, 'without the deadman the object does not move');
  await op.evaluate(() => window.__pad.button(4, true)); // LB: deadman
  await until(op, (x0) => { const s = window.coopTeleop.state; return s.safety.deadman && s.object.held && s.object.center[0] > x0 + 0.015; },
    s0.object.center[0], 'the object centre to move +x with the stick up and LB held');
  await until(op, () => ['enabled', 'moving', 'limited', 'strain'].includes(document.querySelector('#btn-deadman').dataset.state), null, 'the deadman button to show ENABLED, MOVING or LIMITED');
  check(await op.evaluate(() => ['husky', 'dingo'].every((u) => window.coopTeleop.world.units.get(u).arm.shell.visible)), 'Reach shows the shells of both arms in group 4');
  await op.click('#btn-reach');
  await op.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  await sleep(300);
  await op.screenshot({ path: join(artifacts, 'operator-view.png') });
  const s1 = await S(op);
  log(`object moved ${(s1.object.center[0] - s0.object.center[0]).toFixed(3)} m in x (held, ⌀ ${s1.object.diameter.toFixed(3)} m); screenshot kept`);

  h.step = 'releasing the deadman stops motion';
  await op.evaluate(() => window.__pad.button(4, false)); // stick still pushed
  await until(op, () => { const s = window.coopTeleop.state; return !s.safety.deadman && !s.motion.active; }, null, 'deadman released and motion inactive');
  await sleep(250);
  const r0 = await S(op);
  await sleep(600);
  const r1 = await S(op);
  check(dist(r0.object.center, r1.object.center) < 5e-4, `the object stops (moved ${dist(r0.object.center, r1.object.center).toFixed(5)} m after release)`);
  check(r1.robots.every((r) => !r.base || r.base.cmd.every((v) => v === 0)), 'every base command is zero');
  await op.evaluate(() => window.__pad.axis(1, 0));
  log('deadman released with the stick still up: object still, base commands zero');

  h.step = 'blur and gamepad disconnect pause input';
  await op.evaluate(() => window.__pad.button(4, true));
  await until(op, () => window.coopTeleop.state.safety.deadman, null, 'deadman held again');
  await op.evaluate(() => window.dispatchEvent(new Event('blur')));
  await until(op, () => !window.coopTeleop.state.safety.deadman, null, 'the deadman to drop on window blur although LB is held');
  await until(op, () => /Input paused/.test(document.querySelector('#alerts').textContent), null, 'an "input paused" banner');
  await op.evaluate(() => window.dispatchEvent(new Event('focus')));
  await sleep(300);
  check(!(await S(op)).safety.deadman, 'still disabled after focus while LB stays held');
  await op.evaluate(() => window.__pad.button(4, false));
  await sleep(150);
  await op.evaluate(() => window.__pad.button(4, true));
  await until(op, () => window.coopTeleop.state.safety.deadman, null, 'release-and-press to enable again');
  await op.evaluate(() => window.dispatchEvent(new Event('pagehide')));
  await until(op, () => !window.coopTeleop.state.safety.deadman, null, 'the deadman to drop on page hide');
  await op.evaluate(() => window.__pad.button(4, false));
  await sleep(150);
  await op.evaluate(() => window.__pad.button(4, true));
  await until(op, () => window.coopTeleop.state.safety.deadman, null, 'release-and-press to enable after page hide');
  await op.evaluate(() => window.__pad.disconnect());
  await until(op, () => !window.coopTeleop.state.safety.deadman, null, 'the deadman to drop on gamepad disconnect');
  await op.evaluate(() => { window.__pad.button(4, false); window.__pad.connect(); });
  await until(op, () => !/Input paused/.test(document.querySelector('#alerts').textContent), null, 'the pause to end once released');
  log('blur, page hide and gamepad disconnect: zero command, deadman released, re-enable needs a release');

  h.step = 'direct selection';
  await op.keyboard.press('Digit1');
  await until(op, () => window.coopTeleop.state.mode.group === 1, null, 'group 1');
  await sleep(200);
  const husky = robot(await S(op), 'husky');
  const hp = await op.evaluate((p) => window.coopTeleop.view.toClient(p), [husky.base.pose.p[0], husky.base.pose.p[1], 0.3]);
  await op.mouse.click(hp.x, hp.y);
  await until(op, () => window.coopTeleop.state.mode.targets.join() === 'husky.base', null, 'a click on the husky base in the 3D view to select it');
  await op.click('.part-chip[data-part="dingo.base"]');
  await until(op, () => window.coopTeleop.state.mode.targets.join() === 'dingo.base' && document.querySelector('#mode-targets').textContent === 'dingo.base', null, 'the unit list to select dingo.base');
  await op.keyboard.press('Digit5');
  await until(op, () => window.coopTeleop.state.mode.group === 5, null, 'group 5');
  await op.click('.part-chip[data-part="dingo.base"]');
  await op.click('.part-chip[data-part="husky.base"]');
  check(/dingo\.base leads/.test(await text(op, '#pending-text')), 'the pending bar says the first picked base leads');
  await op.click('#btn-apply');
  await until(op, () => { const m = window.coopTeleop.state.mode; return m.group === 5 && m.leader === 'dingo.base'; }, null, 'Apply to select group 5 led by dingo.base');
  await op.keyboard.press('Digit1');
  await op.click('.part-chip[data-part="dingo.base"]');
  await until(op, () => window.coopTeleop.state.mode.targets.join() === 'dingo.base', null, 'group 1 on dingo.base');
  log('3D click → husky.base; list → dingo.base; group 5 set picked and applied with dingo leading');

  h.step = 'the gamepad rumbles when a limit starts acting';
  await op.evaluate(() => { window.__pad.effects.length = 0; window.__limitSeen = false; window.coopTeleop.conn.addEventListener('state', (e) => { if (e.detail.safety.limits.length) window.__limitSeen = true; }); });
  await op.evaluate(() => window.__pad.button(4, true)); // LB
  await until(op, () => window.coopTeleop.state.safety.deadman && !window.coopTeleop.state.safety.rearm, null, 'the deadman held and armed');
  await op.evaluate(() => window.__pad.axis(1, -1)); // full stick forward from rest: dingo.base's acceleration limit acts
  await until(op, () => window.__limitSeen, null, 'a limit to act on dingo.base at full stick from rest');
  await until(op, () => window.__pad.effects.some((e) => e.type === 'dual-rumble'), null, 'a dual-rumble effect on the emulated actuator');
  await op.evaluate(() => { window.__pad.axis(1, 0); window.__pad.button(4, false); });
  await until(op, () => window.coopTeleop.state.robots.every((r) => !r.base || r.base.cmd.every((v) => v === 0)), null, 'the bases to stop');
  log(`rumble: ${JSON.stringify(await op.evaluate(() => window.__pad.effects[0]))} when the limit began`);

  h.step = 'on-screen stick drives a base in group 1 (mouse)';
  const stick = await op.$('#stick-left .stick-base');
  const box = await stick.boundingBox();
  const cx = box.x + box.width / 2;
  const cy = box.y + box.height / 2;
  const d0 = robot(await S(op), 'dingo').base.pose.p;
  await op.keyboard.down('Space'); // keyboard deadman: a mouse cannot hold two things
  await op.mouse.move(cx, cy);
  await op.mouse.down();
  await op.mouse.move(cx, cy - box.height * 0.4, { steps: 4 });
  await until(op, () => { const b = window.coopTeleop.state.robots.find((r) => r.id === 'dingo').base; return b.cmd[0] > 0.05; }, null, 'dingo.base to get a forward command');
  await until(op, (p) => { const b = window.coopTeleop.state.robots.find((r) => r.id === 'dingo').base; return Math.hypot(b.pose.p[0] - p[0], b.pose.p[1] - p[1]) > 0.03; }, d0, 'dingo.base to move');
  await op.mouse.up();
  await op.keyboard.up('Space');
  await until(op, () => window.coopTeleop.state.robots.find((r) => r.id === 'dingo').base.cmd.every((v) => v === 0), null, 'the base command to return to zero');
  const d1 = robot(await S(op), 'dingo').base.pose.p;
  log(`mouse stick + Space: dingo.base moved ${Math.hypot(d1[0] - d0[0], d1[1] - d0[1]).toFixed(3)} m`);

  h.step = 'on-screen deadman and stick with two touch points';
  const cdp = await opCtx.newCDPSession(op);
  const dm = await (await op.$('#btn-deadman')).boundingBox();
  const dmP = { x: dm.x + dm.width / 2, y: dm.y + dm.height / 2, id: 1 };
  const st0 = { x: cx, y: cy, id: 2 };
  const touch = (type, points) => cdp.send('Input.dispatchTouchEvent', { type, touchPoints: points.map((p) => ({ x: p.x, y: p.y, id: p.id, radiusX: 4, radiusY: 4, force: 1 })) });
  await touch('touchStart', [dmP]);
  await touch('touchStart', [dmP, st0]);
  for (let k = 1; k <= 4; k += 1) await touch('touchMove', [dmP, { ...st0, y: cy + (box.height * 0.4 * k) / 4 }]);
  await until(op, () => { const b = window.coopTeleop.state.robots.find((r) => r.id === 'dingo').base; return b.cmd[0] < -0.05; }, null, 'dingo.base to get a backward command from touch');
  await touch('touchEnd', []);
  await until(op, () => window.coopTeleop.state.robots.find((r) => r.id === 'dingo').base.cmd.every((v) => v === 0) && !window.coopTeleop.state.safety.deadman, null, 'the base to stop when the fingers lift');
  log('touch: deadman held with one finger, stick dragged with another');

  h.step = 'e-stop latches until reset, then the deadman must be released once';
  await op.evaluate(() => window.__pad.button(4, true)); // deadman held through e-stop and reset
  await until(op, () => window.coopTeleop.state.safety.deadman, null, 'deadman held');
  await tap(op, 1); // B
  await until(op, () => window.coopTeleop.state.safety.estop && !!document.querySelector('.alert-estop'), null, 'the e-stop banner');
  check(await op.$eval('body', (b) => b.classList.contains('estop')), 'the page is framed red');
  await sleep(300);
  check((await S(op)).safety.estop, 'the e-stop stays latched');
  await tap(op, 9); // Start
  await until(op, () => !window.coopTeleop.state.safety.estop && window.coopTeleop.state.safety.rearm, null, 'the e-stop to clear on Start and ask for a re-arm');
  await until(op, () => /Release and press the deadman/.test(document.querySelector('#alerts').textContent) && document.querySelector('#btn-deadman').dataset.state === 'rearm', null, 'the re-arm banner and deadman button');
  check(!(await S(op)).safety.active, 'no motion allowed before the re-arm');
  await op.evaluate(() => window.__pad.button(4, false));
  await until(op, () => !window.coopTeleop.state.safety.rearm, null, 're-armed by the release');
  log('e-stop: latched with a red banner, cleared by Start, deadman release asked for and done');

  h.step = 'Esc is the e-stop for the operator, and it closes the help so its banner shows';
  await op.keyboard.press('KeyH');
  await until(op, () => !document.querySelector('#help').hidden, null, 'the help open');
  check(/Esc is the E-STOP/.test(await text(op, '#help-esc')), 'the help says Esc is the e-stop');
  await op.keyboard.press('Escape');
  await until(op, () => window.coopTeleop.state.safety.estop && document.querySelector('#help').hidden && !!document.querySelector('.alert-estop'), null, 'Esc to latch the e-stop, close the help and show the banner');
  check((await text(op, '.alert-estop')).includes('by you'), `the banner says who stopped (shown: "${await text(op, '.alert-estop')}")`);
  await op.keyboard.press('Enter');
  await until(op, () => !window.coopTeleop.state.safety.estop, null, 'Enter to reset');
  log('operator: Esc with the help open → e-stop latched, help closed, banner "by you"; Enter reset it');

  h.step = 'help overlay, speed scale, remapping saved in the browser';
  await tap(op, 8); // Back
  await until(op, () => !document.querySelector('#help').hidden && /Deadman/.test(document.querySelector('#help').textContent), null, 'the help overlay on Back');
  check(/LB/.test(await text(op, '#help')) && /Space/.test(await text(op, '#help')), 'the help lists the gamepad and keyboard deadman');
  await tap(op, 8);
  await until(op, () => document.querySelector('#help').hidden, null, 'Back to close the help');
  await tap(op, 13); // D-pad down: speed −10 %
  await until(op, () => window.coopTeleop.settings.speed === 0.9 && document.querySelector('.speed-value').textContent === '90 %', null, 'the speed scale to drop to 90 %');
  await op.click('#btn-settings');
  await op.click('#settings tr:has-text("Cycle mode group") button');
  await until(op, () => /Press the button/.test(document.querySelector('#remap-prompt').textContent), null, 'the remap prompt');
  await tap(op, 2); // X becomes "cycle group"
  await until(op, () => window.coopTeleop.settings.pad.buttons.cycle_group === 2, null, 'cycle group remapped to X');
  check((await op.evaluate(() => window.coopTeleop.settings.pad.buttons.toggle_axes)) === 3, 'the action that had X gets Y (swap)');
  await op.click('#settings-close');
  await op.reload();
  await until(op, () => window.coopTeleop?.role === 'operator' && window.coopTeleop.state && window.coopTeleop.input.padId, null, 'the reloaded page to operate again (token kept for the tab)');
  check((await op.evaluate(() => [window.coopTeleop.settings.pad.buttons.cycle_group, window.coopTeleop.settings.speed].join())) === '2,0.9', 'mapping and speed scale survive a reload');
  const g0 = (await S(op)).mode.group;
  await sleep(300);
  await tap(op, 2);
  await until(op, (g) => window.coopTeleop.state.mode.group !== g, g0, 'the remapped X to cycle the group');
  await op.click('#btn-settings');
  await op.click('#remap-reset');
  await op.click('#settings-close');
  await tap(op, 12); // D-pad up
  await until(op, () => window.coopTeleop.settings.pad.buttons.cycle_group === 3 && window.coopTeleop.settings.speed === 1, null, 'defaults restored');
  await op.keyboard.press('Digit1');
  await op.click('.part-chip[data-part="dingo.base"]');
  await until(op, () => window.coopTeleop.state.mode.targets.join() === 'dingo.base', null, 'group 1 on dingo.base again');
  log('help on Back; D-pad speed scale; X remapped to cycle group, kept across a reload; defaults restored');

  h.step = 'observer';
  const obsCtx = await browser.newContext({ viewport: { width: 1100, height: 760 } });
  const obs = await obsCtx.newPage();
  watchConsole(obs, 'observer');
  await obs.goto(`${base}/`);
  await until(obs, () => window.coopTeleop?.role === 'observer' && window.coopTeleop.state, null, 'the observer page to connect');
  check((await text(obs, '#role-badge')) === 'OBSERVER', 'observer badge');
  await until(obs, () => window.coopTeleop.state.mode.group === 1 && document.querySelector('#mode-targets').textContent === 'dingo.base', null, 'the observer to show the operator\'s mode');
  check((await text(obs, '#mode-group')) === (await text(op, '#mode-group')), 'same group number on both pages');
  check((await text(obs, '#mode-name')) === (await text(op, '#mode-name')), 'same mode name on both pages');
  const controls = await obs.evaluate(() => ({
    data: document.querySelectorAll('[data-control]').length,
    deck: document.querySelector('#deck').children.length,
    ids: ['#btn-deadman', '#btn-estop', '#btn-reset', '#btn-cycle-group', '#btn-cycle-target', '#stick-left', '#stick-right', '#btn-settings'].filter((s) => document.querySelector(s)),
    clickable: document.querySelectorAll('button.group-chip, button.part-chip').length,
    operate: !!document.querySelector('#btn-operate'),
  }));
  check(controls.data === 0 && controls.deck === 0 && controls.ids.length === 0 && controls.clickable === 0, `no controls on the observer page (found ${JSON.stringify(controls)})`);
  check(controls.operate, 'the observer can ask to operate');
  await until(op, () => Number(document.querySelector('#st-observers').textContent) >= 1, null, 'the operator to count the observer');
  await obs.evaluate(() => window.coopTeleop.conn.send({ type: 'command', seq: 1, axes: [1, 0, 0, 0, 0, 0], deadman: true }));
  await until(obs, () => window.coopTeleop.errors.some((e) => e.code === 'read_only'), null, 'a command forced from the observer page to be refused with read_only');
  const raw = await obs.evaluate((url) => new Promise((resolve) => {
    const ws = new WebSocket(url);
    const t = setTimeout(() => resolve('timeout'), 4000);
    ws.onmessage = (e) => {
      const m = JSON.parse(e.data);
      if (m.type === 'hello') ws.send(JSON.stringify({ type: 'cycle_group' }));
      if (m.type === 'error') { clearTimeout(t); ws.close(); resolve(m.code); }
    };
  }), `${base.replace(/^http/, 'ws')}/ws?role=observer`);
  check(raw === 'read_only', `a raw observer socket's cycle_group is refused with read_only (got ${raw})`);
  check((await S(op)).mode.group === 1, 'the refused request changed nothing');
  log('observer: same mode, no controls, forced command → read_only, raw socket → read_only');

  h.step = 'observer: Esc closes the help and stops nothing; the stop button latches the e-stop; reset is refused';
  await obs.keyboard.press('KeyH');
  await until(obs, () => !document.querySelector('#help').hidden, null, 'the observer help open');
  check(/Esc closes this window/.test(await text(obs, '#help-esc')), 'the observer help says Esc closes it');
  await obs.keyboard.press('Escape');
  await until(obs, () => document.querySelector('#help').hidden, null, 'Esc to close the observer help');
  await sleep(300);
  check(!(await S(obs)).safety.estop, 'an observer\'s Esc stops nothing');
  await obs.click('#btn-observer-estop');
  await until(obs, () => { const s = window.coopTeleop.state; return s.safety.estop && s.safety.estop_by?.role === 'observer' && s.safety.estop_by.session === window.coopTeleop.conn.session; }, null, 'the observer stop to latch the e-stop, by this observer');
  await until(obs, () => /E-STOP LATCHED by you/.test(document.querySelector('.alert-estop')?.textContent ?? ''), null, 'the observer banner "by you"');
  await until(op, () => /by an observer \(session \d+\)/.test(document.querySelector('.alert-estop')?.textContent ?? ''), null, 'the operator banner to say an observer stopped');
  await obs.evaluate(() => window.coopTeleop.conn.send({ type: 'reset' }));
  await until(obs, () => window.coopTeleop.errors.filter((e) => e.code === 'read_only').length >= 2, null, 'the observer\'s reset to be refused with read_only');
  await sleep(300);
  check((await S(op)).safety.estop, 'the e-stop stays latched after the observer\'s reset');
  await tap(op, 9); // Start
  await until(op, () => !window.coopTeleop.state.safety.estop, null, 'the operator to reset it');
  log('observer: Esc closed the help only; E-STOP button latched (estop_by observer); its reset refused; the operator reset it');

  h.step = 'observer claims the operator role';
  await obs.click('#btn-operate');
  await obs.fill('#claim-token', token);
  await obs.click('#claim-submit');
  await until(obs, () => /someone else operates|takeover/i.test(document.querySelector('#claim-msg').textContent), null, 'operator_busy without takeover');
  await obs.check('#claim-takeover');
  await obs.click('#claim-submit');
  await until(obs, () => window.coopTeleop.role === 'operator' && !!document.querySelector('#btn-deadman'), null, 'the observer to become the operator with its deck');
  await until(op, () => window.coopTeleop.role === 'observer' && !document.querySelector('[data-control]'), null, 'the old operator to become an observer with no controls');
  log('claim: busy without takeover, operator with takeover; the old operator lost its controls');

  h.step = 'reconnect with backoff';
  await obs.evaluate(() => window.coopTeleop.conn.simulateDrop());
  await until(obs, () => !!document.querySelector('.alert-conn') && document.querySelector('#conn-pill').textContent === 'reconnecting', null, 'the dropped connection to be shown');
  await until(obs, () => window.coopTeleop.conn.status === 'open' && window.coopTeleop.role === 'operator' && !document.querySelector('.alert-conn'), null, 'an automatic reconnection as operator', 10000);
  log('dropped link shown, reconnected automatically as operator');

  await opCtx.close();
  await obsCtx.close();
  await tunedChecks();
  await panelChecks(harness());
  await layoutChecks();
  await coldLoad();
  await staleVeil();

  h.step = 'no console errors';
  await sleep(200);
  check(consoleErrors.length === 0, consoleErrors.join('\n'));
}, 'all browser checks passed', 'FAILED — ');
