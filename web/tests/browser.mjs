// browser.mjs — end-to-end checks of the web console in headless Chromium (playwright-core),
// against running servers:
//   node web/tests/browser.mjs <base-url> <operator-token> <artifact-dir> <tuned-url> <tuned-json>
// Run by `cargo test --test browser` (tests/browser.rs), which starts the real server binary
// twice: on its default config, and (<tuned-url>, same token) on one whose watchdog, command rate
// and strain thresholds differ from the defaults (<tuned-json>: {watchdog_s, command_rate_hz,
// warn_m, freeze_m}), where the page must follow its hello rather than the defaults.
// The gamepad is emulated by an init script (headless Chromium has none); the on-screen stick is
// dragged with the mouse and with two touch points; state is read from the page's own stream
// and from raw WebSockets. Exits non-zero with a message naming the failed check.

import { chromium } from 'playwright-core';
import { existsSync, mkdirSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';
import { inflateSync } from 'node:zlib';

const [base, token, artifacts, tunedBase, tunedJson] = process.argv.slice(2);
if (!base || !token || !artifacts || !tunedBase || !tunedJson) {
  console.error('usage: node web/tests/browser.mjs <base-url> <operator-token> <artifact-dir> <tuned-url> <tuned-json>');
  process.exit(2);
}
const tuned = JSON.parse(tunedJson);
const executablePath = process.env.CHROMIUM || '/usr/bin/chromium';
if (!existsSync(executablePath)) {
  console.error(`Chromium not found at ${executablePath}: install it (apt-get install -y chromium) or set CHROMIUM`);
  process.exit(3);
}
mkdirSync(artifacts, { recursive: true });

const started = Date.now();
const log = (msg) => console.log(`[${((Date.now() - started) / 1000).toFixed(1).padStart(5)} s] ${msg}`);
let step = 'start';
function check(cond, msg) { if (!cond) throw new Error(`${step}: ${msg}`); }

// --- an emulated standard gamepad (17 buttons, 4 axes), controlled through window.__pad
function gamepadInit() {
  const pad = {
    id: 'Emulated standard gamepad (coop-teleop test)', index: 0, connected: true, mapping: 'standard',
    axes: [0, 0, 0, 0], buttons: Array.from({ length: 17 }, () => ({ pressed: false, touched: false, value: 0 })),
    timestamp: 0, vibrationActuator: null,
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
async function until(page, fn, arg, what, timeout = 8000) {
  try {
    await page.waitForFunction(fn, arg, { timeout, polling: 50 });
  } catch (e) {
    throw new Error(`${step}: timed out after ${timeout} ms waiting for ${what}`);
  }
}
const text = (page, sel) => page.$eval(sel, (n) => n.textContent.trim());
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const dist = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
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
async function operate(ctx, url, name) {
  const page = await ctx.newPage();
  watchConsole(page, name);
  await page.goto(`${url}/?token=${encodeURIComponent(token)}`);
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
async function tunedChecks() {
  const ctx = await browser.newContext({ viewport: { width: 1280, height: 860 } });
  step = 'tuned console: load and connect';
  const page = await operate(ctx, tunedBase, 'tuned operator');
  const h = await page.evaluate(() => window.coopTeleop.hello);
  const said = { watchdog_s: h.control.watchdog_s, command_rate_hz: h.server.command_rate_hz, warn_m: h.control.strain.warn_m, freeze_m: h.control.strain.freeze_m };
  check(Object.entries(tuned).every(([k, v]) => said[k] === v), `its hello carries the tuned settings ${tunedJson} (got ${JSON.stringify(said)})`);
  await tunedRate(page);
  await tunedWatchdog(page);
  await tunedFractionLimit(page);
  await tunedStrain(page);
  await ctx.close();
}

async function tunedRate(page) {
  step = 'tuned console: commands at its command rate';
  const rate = tuned.command_rate_hz;
  const hz = await commandRate(page);
  check(hz > 0.8 * rate && hz < 1.2 * rate, `commands reach the server at about ${rate} Hz (measured ${hz.toFixed(1)} Hz)`);
  await until(page, (r) => document.querySelector('#st-rate').textContent.endsWith(`/ ${r} Hz`), rate, `the Input panel to compare the rate sent with ${rate} Hz`);
  log(`tuned console: commands at ${hz.toFixed(1)} Hz (hello: ${rate} Hz)`);
}

async function tunedWatchdog(page) {
  step = 'tuned console: the watchdog in the help and the Safety panel';
  const w = tuned.watchdog_s;
  await until(page, (t) => document.querySelector('#st-watchdog').textContent === `ok (limit ${t} s)`, w, `the Watchdog row to say ok (limit ${w} s)`);
  await page.keyboard.press('KeyH');
  await until(page, (t) => !document.querySelector('#help').hidden && document.querySelector('#help').textContent.includes(`Commands older than ${t} s count as zero`), w, `the help to say commands older than ${w} s count as zero`);
  await page.keyboard.press('KeyH');
  log(`tuned console: help and Safety panel state the ${w} s watchdog`);
}

async function tunedFractionLimit(page) {
  step = 'tuned console: a fraction limit as a percentage of the limit';
  // Every state with a fraction limit, with the Safety panel's limit lines as that state drew them.
  await page.evaluate(() => {
    window.__fractionLimits = [];
    window.coopTeleop.conn.addEventListener('state', (e) => {
      const fractions = e.detail.safety.limits.filter((l) => l.unit === 'fraction');
      if (fractions.length) window.__fractionLimits.push({ fractions, shown: document.querySelector('#st-limits').textContent });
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
  for (const { fractions, shown } of await page.evaluate(() => window.__fractionLimits)) {
    for (const l of fractions) {
      const line = new RegExp(`${l.part} ${l.kind.replace(/_/g, ' ')} · margin [−-]?\\d+ % of the limit`);
      check(line.test(shown), `the ${l.kind} limit (margin ${l.margin} of the limit) reads as a percentage of the limit, not as m/s or a bare number (shown: "${shown}")`);
    }
  }
  log(`tuned console: husky.base at full stick from rest, Safety panel: "${await page.evaluate(() => window.__fractionLimits[0].shown)}"`);
}

async function tunedStrain(page) {
  step = 'tuned console: grasp strain against its thresholds';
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
  const guard = await text(page, '#st-guard');
  const mm = (m) => `${Number((m * 1000).toPrecision(3))} mm`;
  check(guard.includes(mm(tuned.warn_m)) && guard.includes(mm(tuned.freeze_m)), `the Strain guard row states both thresholds (shown: "${guard}")`);
  log(`tuned console: strain ${(await text(page, '#st-strain'))} amber; guard "${guard}"`);
}

const browser = await chromium.launch({
  executablePath,
  headless: true,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync', '--enable-unsafe-swiftshader'],
});
let failed = null;
try {
  const opCtx = await browser.newContext({ viewport: { width: 1280, height: 860 }, hasTouch: true });
  await opCtx.addInitScript(gamepadInit);

  step = 'load and connect';
  const op = await operate(opCtx, base, 'operator');
  check((await text(op, '#role-badge')) === 'OPERATOR', 'role badge says OPERATOR');
  check(!(await op.evaluate(() => location.search)).includes('token'), 'the token is removed from the address bar');
  await until(op, () => /ms/.test(document.querySelector('#st-latency')?.textContent ?? ''), null, 'a ping/pong round trip');
  check((await text(op, '#st-conn')) === 'connected', 'status says connected');
  await until(op, () => !!window.coopTeleop.input.padId, null, 'the emulated gamepad to be seen');
  log(`connected as operator; ${await text(op, '#st-latency')} round trip`);

  step = 'canvas renders';
  await sleep(400);
  const canvas = await op.$('#view-canvas');
  const png = decodePng(await canvas.screenshot());
  const stats = imageStats(png);
  const sample = await op.evaluate(() => window.coopTeleop.view.samplePixels());
  check(stats.variance > 40 && stats.colours > 50, `the canvas screenshot is not blank (variance ${stats.variance.toFixed(1)}, ${stats.colours} colours)`);
  check(sample.variance > 40 && sample.distinct > 20, `the WebGL frame read back is not blank (variance ${sample.variance.toFixed(1)})`);
  log(`canvas ${png.width}×${png.height}: luminance variance ${stats.variance.toFixed(0)}, ${stats.colours} colours`);

  step = 'steady command rate';
  const hz = await commandRate(op);
  check(hz > 40 && hz < 60, `commands reach the server at about 50 Hz (measured ${hz.toFixed(1)} Hz)`);
  log(`commands at ${hz.toFixed(1)} Hz (server-side sequence numbers)`);

  step = 'cycle buttons change the displayed mode';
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

  step = 'gamepad moves the object in group 4';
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
  await until(op, () => document.querySelector('#btn-deadman').dataset.state === 'enabled', null, 'the deadman button to show ENABLED');
  check(await op.evaluate(() => ['husky', 'dingo'].every((u) => window.coopTeleop.world.units.get(u).arm.shell.visible)), 'Reach shows the shells of both arms in group 4');
  await op.click('#btn-reach');
  await op.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  await sleep(300);
  await op.screenshot({ path: join(artifacts, 'operator-view.png') });
  const s1 = await S(op);
  log(`object moved ${(s1.object.center[0] - s0.object.center[0]).toFixed(3)} m in x (held, ⌀ ${s1.object.diameter.toFixed(3)} m); screenshot kept`);

  step = 'releasing the deadman stops motion';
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

  step = 'blur and gamepad disconnect pause input';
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

  step = 'direct selection';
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

  step = 'on-screen stick drives a base in group 1 (mouse)';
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

  step = 'on-screen deadman and stick with two touch points';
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

  step = 'e-stop latches until reset, then the deadman must be released once';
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

  step = 'help overlay, speed scale, remapping saved in the browser';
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

  step = 'observer';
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

  step = 'observer claims the operator role';
  await obs.click('#btn-operate');
  await obs.fill('#claim-token', token);
  await obs.click('#claim-submit');
  await until(obs, () => /someone else operates|takeover/i.test(document.querySelector('#claim-msg').textContent), null, 'operator_busy without takeover');
  await obs.check('#claim-takeover');
  await obs.click('#claim-submit');
  await until(obs, () => window.coopTeleop.role === 'operator' && !!document.querySelector('#btn-deadman'), null, 'the observer to become the operator with its deck');
  await until(op, () => window.coopTeleop.role === 'observer' && !document.querySelector('[data-control]'), null, 'the old operator to become an observer with no controls');
  log('claim: busy without takeover, operator with takeover; the old operator lost its controls');

  step = 'reconnect with backoff';
  await obs.evaluate(() => window.coopTeleop.conn.simulateDrop());
  await until(obs, () => !!document.querySelector('.alert-conn') && document.querySelector('#conn-pill').textContent === 'reconnecting', null, 'the dropped connection to be shown');
  await until(obs, () => window.coopTeleop.conn.status === 'open' && window.coopTeleop.role === 'operator' && !document.querySelector('.alert-conn'), null, 'an automatic reconnection as operator', 10000);
  log('dropped link shown, reconnected automatically as operator');

  await opCtx.close();
  await obsCtx.close();
  await tunedChecks();

  step = 'no console errors';
  await sleep(200);
  check(consoleErrors.length === 0, consoleErrors.join('\n'));
} catch (e) {
  failed = e;
} finally {
  await browser.close();
}
if (failed) {
  console.error(`FAILED — ${failed.message}`);
  process.exit(1);
}
log('all browser checks passed');
