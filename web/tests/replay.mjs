// replay.mjs — the replay page (`coop-teleop replay FILE`) in headless Chromium (playwright-core):
//   node web/tests/replay.mjs <replay-url> <artifact-dir>
// Run by `cargo test --test browser` (tests/browser.rs), which records a session in which the
// operator drives dingo.base forward, then serves it with `coop-teleop replay`. Checks: the
// timeline shows (with the recorded events marked on it) and the page has no operator controls;
// play advances the time and moves dingo's base in the 3D view; Space pauses; Home, a click on
// the seek bar and → seek; at 1440×900, 1280×720, 1024×768 (touch) and 390×844 (touch) nothing
// overflows and the timeline's controls are on screen, each layout kept as a screenshot. Exits
// non-zero with a message naming the failed check.

import { join } from 'node:path';
import { Harness, dist } from './harness.mjs';

const h = new Harness('web/tests/replay.mjs', ['replay-url', 'artifact-dir']);
const [base, artifacts] = [h.args[0], h.artifacts(h.args[1])];
const { log, check } = h;
/** Waits for `fn` in the page; the replay's steps get 10 s. */
const until = (page, fn, arg, what, timeout = 10000) => h.until(page, fn, arg, what, timeout);
const stateTime = (page) => page.evaluate(() => window.coopTeleop.state.time);
const dingo = (page) => page.evaluate(() => window.coopTeleop.world.units.get('dingo').base.root.position.toArray());

const LAYOUTS = [
  { width: 1440, height: 900, touch: false },
  { width: 1280, height: 720, touch: false },
  { width: 1024, height: 768, touch: true },
  { width: 390, height: 844, touch: true },
];

async function open(browser, L, errors) {
  const context = await browser.newContext({ viewport: { width: L.width, height: L.height }, hasTouch: L.touch, isMobile: L.touch && L.width < 600 });
  const page = await context.newPage();
  page.on('console', (m) => { if (m.type() === 'error') errors.push(`${L.width}×${L.height}: ${m.text()}`); });
  page.on('pageerror', (e) => errors.push(`${L.width}×${L.height}: ${e.message}`));
  await page.goto(base);
  const ready = () => ({
    replay: Boolean(window.coopTeleop?.hello?.replay), state: Boolean(window.coopTeleop?.state),
    fitted: Boolean(window.coopTeleop?.world?.fitted), timeline: document.getElementById('timeline')?.hidden === false,
    marks: document.querySelectorAll('.tl-mark').length,
  });
  try {
    // Not `world.fitted`: a recording's first ticks may come before the simulator reports a pose.
    await page.waitForFunction(() => window.coopTeleop?.hello?.replay && window.coopTeleop.state
      && document.getElementById('timeline')?.hidden === false && document.querySelectorAll('.tl-mark').length > 0, null, { timeout: 20000, polling: 100 });
  } catch {
    throw new Error(`${h.step}: the replay page did not get ready in 20 s: ${JSON.stringify(await page.evaluate(ready))}; console: ${errors.join(' | ')}`);
  }
  return { context, page };
}

/** The full walk through the timeline, on the first layout. */
async function walk(page) {
  h.step = 'no operator controls';
  const controls = await page.evaluate(() => ({
    deck: document.getElementById('deck').hidden,
    operate: Boolean(document.getElementById('btn-operate')),
    estop: Boolean(document.getElementById('btn-observer-estop')),
    dataControls: document.querySelectorAll('[data-control]').length,
    badge: document.getElementById('role-badge').textContent.trim(),
    role: window.coopTeleop.role,
  }));
  check(controls.deck && !controls.operate && !controls.estop && controls.dataControls === 0, `controls present: ${JSON.stringify(controls)}`);
  check(controls.badge === 'REPLAY' && controls.role === 'observer', `badge ${controls.badge}, role ${controls.role}`);
  const replay = await page.evaluate(() => window.coopTeleop.hello.replay);
  const marks = await page.$$eval('.tl-mark', (ms) => ms.map((m) => ({ level: m.dataset.level, title: m.title })));
  check(marks.length === replay.events, `${marks.length} marks for ${replay.events} events`);
  check(marks.every((m) => /^\d+\.\d s · .+: .+/.test(m.title) && ['info', 'warning', 'error'].includes(m.level)), `mark titles: ${JSON.stringify(marks.slice(0, 3))}`);
  const colours = await page.$$eval('.tl-mark', (ms) => [...new Set(ms.map((m) => getComputedStyle(m).backgroundColor))]);
  log(`timeline: ${marks.length} event marks (${colours.length} colour(s)), no operator controls`);

  h.step = 'paused at the start';
  const t0 = await stateTime(page);
  check(Math.abs(t0 - replay.start) < 0.01, `starts at ${t0}, the recording at ${replay.start}`);
  await page.waitForTimeout(800);
  check(await stateTime(page) === t0, 'nothing advances before play');

  h.step = 'play';
  // At 1×, so that the pause lands well before the end even on a loaded machine (at 4× the
  // last 60 % of a short recording took 0.6 s, less than a busy machine took to press Space).
  await page.selectOption('#tl-speed', '1');
  await page.click('#tl-play');
  await until(page, (t) => window.coopTeleop.state.time > t, t0 + replay.duration * 0.3, 'the time to advance through 30 % of the recording', 8000);

  h.step = 'Space pauses';
  await page.keyboard.press('Space');
  await until(page, () => document.getElementById('tl-play').dataset.playing === 'false', null, 'the pause');
  // The link hands the page the newest state when the page is ready: wait for the one at the cursor.
  await until(page, () => Math.abs(window.coopTeleop.state.time - window.coopTeleop.timeline.status.time) < 0.01, null, 'the state at the paused cursor');
  const tp = await stateTime(page);
  check(tp < replay.end - 0.1, `paused before the end (${tp})`);
  check(await page.evaluate(() => window.coopTeleop.world.fitted), 'the view framed the robots once their poses came');
  await page.waitForTimeout(700);
  const later = await page.evaluate(() => ({ t: window.coopTeleop.state.time, status: window.coopTeleop.timeline.status }));
  check(Math.abs(later.t - tp) < 0.01, `paused: the time stays (${tp} then ${JSON.stringify(later)})`);

  // Where the pause lands depends on the machine's speed: seek to the recorded drive itself
  // (its deadman press), so that playing on from there must move dingo's base.
  h.step = 'seek to the drive';
  const pressed = await page.evaluate(async () => (await (await fetch('/api/events')).json()).events
    .find((e) => e.kind === 'deadman' && /pressed/.test(e.message))?.time);
  check(typeof pressed === 'number', `the recording has a deadman press (${pressed})`);
  await page.evaluate((t) => window.coopTeleop.timeline.seekTo(t), pressed);
  await until(page, (t) => Math.abs(window.coopTeleop.state.time - t) < 0.05, pressed, 'the state at the deadman press');
  const p0 = await dingo(page);

  h.step = 'play on';
  await page.selectOption('#tl-speed', '4');
  await page.keyboard.press('Space');
  await until(page, (t) => window.coopTeleop.state.time > t, t0 + replay.duration * 0.9, 'the time to advance through 90 % of the recording', 8000);
  const shown = await page.$eval('#tl-time', (n) => n.textContent);
  check(/^\d+\.\d s \/ \d+\.\d s$/.test(shown) && !shown.startsWith('0.0 s'), `time shown: ${shown}`);
  const p1 = await dingo(page);
  check(dist(p0, p1) > 0.05, `dingo's base moved ${dist(p0, p1).toFixed(3)} m in the 3D view`);
  log(`play at 1×, Space pauses (the time stays at ${(tp - replay.start).toFixed(1)} s), plays on at 4×: ${shown}, dingo's base moved ${dist(p0, p1).toFixed(2)} m in the view`);

  h.step = 'seek';
  // `pause`, not the toggle: at 4× the cursor may reach the end (and stop) between reading
  // the status and a click, and the toggle would then start it again.
  await page.evaluate(() => window.coopTeleop.timeline.send({ type: 'pause' }));
  await until(page, () => document.getElementById('tl-play').dataset.playing === 'false', null, 'the pause before seeking');
  await page.keyboard.press('Home');
  await until(page, (t) => Math.abs(window.coopTeleop.state.time - t) < 0.01, replay.start, 'Home to seek to the start');
  const box = await page.$eval('#tl-seek', (n) => { const r = n.getBoundingClientRect(); return [r.x, r.y, r.width, r.height]; });
  await page.mouse.click(box[0] + box[2] * 0.5, box[1] + box[3] / 2);
  const mid = replay.start + replay.duration / 2;
  await until(page, (m) => Math.abs(window.coopTeleop.state.time - m.t) < m.tol, { t: mid, tol: replay.duration * 0.08 }, 'a click mid-bar to seek there');
  // The cursor the keys step from (the last `playback`) and the state shown agree first.
  await until(page, () => Math.abs(window.coopTeleop.timeline.status.time - window.coopTeleop.state.time) < 0.01, null, 'the cursor and the shown state to agree after the click');
  const tm = await stateTime(page);
  await page.keyboard.press('ArrowRight');
  await until(page, (t) => Math.abs(window.coopTeleop.state.time - (t + 1)) < 0.05, tm, '→ to seek 1 s on');
  await page.keyboard.press('ArrowLeft');
  await until(page, (t) => Math.abs(window.coopTeleop.state.time - t) < 0.05, tm, '← to seek 1 s back');
  log(`seek: Home to ${replay.start.toFixed(2)} s, a click mid-bar to ${(tm - replay.start).toFixed(1)} s, → and ← by 1 s`);
}

const errors = [];
await h.run(async (browser) => {
  for (const [i, L] of LAYOUTS.entries()) {
    h.step = `layout ${L.width}×${L.height}`;
    const { context, page } = await open(browser, L, errors);
    if (i === 0) await walk(page);
    h.step = `layout ${L.width}×${L.height}`;
    const m = await page.evaluate(() => {
      const rect = (id) => { const r = document.getElementById(id).getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; };
      return {
        inner: [innerWidth, innerHeight],
        scroll: [document.documentElement.scrollWidth, document.documentElement.scrollHeight],
        play: rect('tl-play'), seek: rect('tl-seek'), speed: rect('tl-speed'), time: rect('tl-time'), view: rect('view'),
      };
    });
    const [iw, ih] = m.inner;
    check(m.scroll[0] <= iw && m.scroll[1] <= ih, `no overflow (page ${m.scroll.join('×')} in ${iw}×${ih})`);
    for (const k of ['play', 'seek', 'speed', 'time']) {
      const [l, t, r, b] = m[k];
      check(l >= 0 && t >= 0 && r <= iw + 0.5 && b <= ih + 0.5 && r - l > 0, `${k} on screen: ${m[k].map(Math.round)}`);
    }
    check(m.seek[2] - m.seek[0] >= Math.min(200, iw * 0.5), `the seek bar is wide enough: ${Math.round(m.seek[2] - m.seek[0])} px`);
    if (L.touch) check(m.play[3] - m.play[1] >= 44 && m.play[2] - m.play[0] >= 44, 'play is a 44 px touch target');
    const viewH = m.view[3] - m.view[1];
    check(viewH >= ih * 0.4, `the 3D view keeps ${Math.round((100 * viewH) / ih)} % of the height`);
    await page.screenshot({ path: join(artifacts, `replay-${L.width}x${L.height}.png`) });
    log(`${L.width}×${L.height}: no overflow, timeline on screen, view ${Math.round((100 * viewH) / ih)} % of the height`);
    await context.close();
  }
  h.step = 'console';
  check(errors.length === 0, `console errors: ${errors.join(' | ')}`);
}, 'replay page: all checks passed');
