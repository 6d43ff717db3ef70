// odometry.mjs — a console localised by odometry (no motion capture) in headless Chromium:
//   node web/tests/odometry.mjs <base-url> <operator-token> <artifact-dir> <starts-json>
// Run by `cargo test --test browser` (tests/browser.rs), which starts two rosbridge test peers
// that stand in for the drivers of two mobile manipulators (they integrate the console's
// velocity commands into odometry) and the real server on a config whose bases are localised by
// that odometry from their start poses (<starts-json>: {"husky": [x, y], …}). Checks: every page
// flags the drift (the ODOMETRY badge in the top bar, the localisation and tracking rows in
// amber); only the operator gets "Re-anchor odometry", which asks first and can be cancelled;
// asked while a base drives it is refused with `moving`, shown as a toast; at rest it re-anchors
// (the bases jump back to their start poses in the state and in the 3D view, the anchor event
// shows as a toast and in the event panel, on the observer's page too); at 1280×720,
// 1024×768 (touch) and 390×844 (touch) the badge is on screen and opens the same question, so
// a phone, which hides the status panel, can re-anchor too; a takeover closes the old
// operator's open question. Exits non-zero with a message
// naming the failed check.

import { join } from 'node:path';
import { Harness, dist, sleep } from './harness.mjs';

const h = new Harness('web/tests/odometry.mjs', ['base-url', 'operator-token', 'artifact-dir', 'starts-json']);
const [base, token, artifactDir, startsJson] = h.args;
const artifacts = h.artifacts(artifactDir);
const starts = JSON.parse(startsJson);
const ids = Object.keys(starts);
const { log, check, until } = h;

const errors = [];
function watch(page, name) {
  page.on('console', (m) => { if (m.type() === 'error') errors.push(`${name}: ${m.text()}`); });
  page.on('pageerror', (e) => errors.push(`${name}: ${e.message}`));
}

/** How far each base is from its start pose (m), from the page's latest state. */
const offStart = (page) => page.evaluate((st) => Object.fromEntries(Object.entries(st).map(([id, [x, y]]) => {
  const p = window.coopTeleop.state.robots.find((r) => r.id === id)?.base?.pose?.p;
  return [id, p ? Math.hypot(p[0] - x, p[1] - y) : null];
})), starts);

/** Where the 3D view draws each base (three.js units, as the view holds them). */
const drawn = (page) => page.evaluate((list) => Object.fromEntries(list.map((id) => [id, window.coopTeleop.world.units.get(id).base.root.position.toArray()])), ids);

/** Opens the page at `url` in a new context and waits for its first state localised by odometry. */
async function open(browser, L, url, name) {
  const ctx = await browser.newContext({ viewport: { width: L.width, height: L.height }, hasTouch: L.touch, isMobile: L.touch && L.width < 600 });
  const page = await ctx.newPage();
  watch(page, name);
  await page.goto(url);
  await until(page, () => {
    const s = window.coopTeleop?.state;
    return s && s.localisation?.up && s.robots.filter((r) => r.base).every((r) => r.base.tracked) && window.coopTeleop.world?.fitted;
  }, null, `the ${name} page localised by odometry`, 20000);
  return { ctx, page };
}

/** The drift as every page shows it: the badge, and the localisation and tracking rows in amber. */
async function flagged(page, who) {
  const shown = await page.evaluate(() => {
    const box = (n) => { if (!n || n.hidden) return null; const r = n.getBoundingClientRect(); return r.width > 0 ? [r.x, r.y, r.right, r.bottom] : null; };
    const loc = document.getElementById('st-localisation');
    return {
      badge: box(document.getElementById('loc-badge')), badgeText: document.getElementById('loc-badge').innerText.trim(),
      loc: loc.textContent, locLevel: loc.dataset.level,
      tracking: [...document.querySelectorAll('#st-tracking .st-item')].map((n) => ({ base: n.dataset.base, level: n.dataset.level, text: n.textContent })),
      button: box(document.getElementById('btn-anchor-odometry')),
    };
  });
  check(shown.badge && /^ODOM(ETRY)?$/.test(shown.badgeText), `${who}: the ODOMETRY badge is in the top bar (${JSON.stringify(shown.badge)})`);
  check(/odometry \(drifting\)/.test(shown.loc) && shown.locLevel === 'warn', `${who}: the localisation row says "odometry (drifting)" in amber ("${shown.loc}", ${shown.locLevel})`);
  for (const id of ids) {
    const t = shown.tracking.find((x) => x.base === id);
    check(t && t.level === 'warn' && /tracked · odometry \(drifting\)/.test(t.text), `${who}: ${id}.base reads "tracked · odometry (drifting)" in amber (${JSON.stringify(t)})`);
  }
  return shown;
}

/** Clicks `selector` and waits for the re-anchor question naming every odometry base. */
async function ask(page, selector) {
  await page.click(selector);
  await until(page, () => document.getElementById('confirm').hidden === false && !!document.getElementById('anchor-confirm'), null, `${selector} to ask before re-anchoring`);
  const text = await page.$eval('#anchor-card', (n) => n.textContent);
  for (const id of ids) check(text.includes(`${id}.base`), `the question names ${id}.base ("${text}")`);
}

const LAYOUTS = [
  { width: 1280, height: 720, touch: false },
  { width: 1024, height: 768, touch: true },
  { width: 390, height: 844, touch: true },
];

await h.run(async (browser) => {
  h.step = 'operator: the drift is flagged';
  const { ctx: opCtx, page: op } = await open(browser, { width: 1440, height: 900, touch: false }, `${base}/?token=${encodeURIComponent(token)}`, 'operator');
  await until(op, () => window.coopTeleop.role === 'operator', null, 'the operator role');
  const atStart = await offStart(op);
  check(ids.every((id) => atStart[id] !== null && atStart[id] < 0.01), `the bases start at their start poses (${JSON.stringify(atStart)})`);
  const opShown = await flagged(op, 'operator');
  check(opShown.button, 'the operator has "Re-anchor odometry" on screen');
  log(`operator: badge, "${opShown.loc}" in amber, ${ids.length} bases "tracked · odometry (drifting)"; the re-anchor button shown`);

  h.step = 'observer: flagged, no re-anchor';
  const { ctx: obsCtx, page: obs } = await open(browser, { width: 1280, height: 800, touch: false }, `${base}/`, 'observer');
  await until(obs, () => window.coopTeleop.role === 'observer', null, 'the observer role');
  const obsShown = await flagged(obs, 'observer');
  check(!obsShown.button, 'an observer has no re-anchor button');
  await obs.click('#loc-badge');
  await until(obs, () => [...document.querySelectorAll('.toast')].some((n) => /Localised by odometry, which drifts/.test(n.textContent)), null, 'the observer\'s badge to explain the drift');
  check(await obs.evaluate(() => document.getElementById('confirm').hidden), 'the observer\'s badge asks nothing');
  log('observer: flagged the same way, no button; its badge explains, asks nothing');

  h.step = 'cancel asks and sends nothing';
  await ask(op, '#btn-anchor-odometry');
  await op.click('#anchor-cancel');
  await sleep(300);
  check(await op.evaluate(() => document.getElementById('confirm').hidden), 'Cancel closes the question');

  h.step = 'drive husky.base forward';
  const driver = ids[0];
  await op.evaluate((t) => window.coopTeleop.conn.send({ type: 'select', group: 1, targets: [t] }), `${driver}.base`);
  await until(op, (t) => window.coopTeleop.state.mode.targets.join() === t, `${driver}.base`, `group 1 on ${driver}.base`);
  await op.keyboard.down('Space');
  await op.keyboard.down('KeyW');
  await until(op, (id) => (window.coopTeleop.state.robots.find((r) => r.id === id).base.pose.p[0]) > 0.2, driver, `${driver}.base to drive 0.2 m`, 15000);

  h.step = 're-anchor refused while driving';
  await ask(op, '#btn-anchor-odometry');
  await op.click('#anchor-confirm');
  await until(op, () => window.coopTeleop.errors.some((e) => e.code === 'moving'), null, 'the console to refuse with `moving`');
  await until(op, () => [...document.querySelectorAll('.toast')].some((n) => /^moving: /.test(n.textContent)), null, 'the refusal as a toast');
  log(`driving ${driver}.base: re-anchor asked, confirmed, refused with "moving" (toast)`);

  h.step = 're-anchor at rest';
  await op.keyboard.up('KeyW');
  await op.keyboard.up('Space');
  await until(op, () => window.coopTeleop.state.robots.filter((r) => r.base).every((r) => r.base.cmd.every((v) => v === 0)), null, 'the bases at rest');
  await sleep(800); // no base coasting any more
  const driven = await offStart(op);
  check(driven[driver] > 0.2, `${driver}.base drove away from its start pose (${JSON.stringify(driven)})`);
  const before = await drawn(op);
  await ask(op, '#btn-anchor-odometry');
  await op.click('#anchor-confirm');
  await until(op, (st) => Object.entries(st).every(([id, [x, y]]) => {
    const p = window.coopTeleop.state.robots.find((r) => r.id === id).base.pose.p;
    return Math.hypot(p[0] - x, p[1] - y) < 0.01;
  }), starts, 'the bases back at their start poses');
  await until(op, () => [...document.querySelectorAll('.toast')].some((n) => /^Odometry re-anchored: .*husky\.base/.test(n.textContent)), null, 'the operator\'s toast');
  await until(obs, () => [...document.querySelectorAll('.toast')].some((n) => /^Odometry re-anchored: /.test(n.textContent)), null, 'the observer\'s toast');
  await until(op, () => [...document.querySelectorAll('#ev-list .ev-row')].some((n) => n.dataset.kind === 'anchor'), null, 'the anchor event in the event panel');
  await sleep(300);
  const after = await drawn(op);
  check(dist(before[driver], after[driver]) > 0.2, `the 3D view moved ${driver}.base back (${JSON.stringify(before[driver])} → ${JSON.stringify(after[driver])})`);
  await flagged(op, 'operator after re-anchoring');
  await op.screenshot({ path: join(artifacts, 'odometry-anchored.png') });
  log(`at rest: re-anchored, ${driver}.base back ${driven[driver].toFixed(2)} m to its start pose in the state and the view; toasts on both pages, the event listed`);
  await obsCtx.close();
  await opCtx.close();

  for (const L of LAYOUTS) {
    h.step = `layout ${L.width}×${L.height}`;
    const { ctx, page } = await open(browser, L, `${base}/?token=${encodeURIComponent(token)}&takeover=1`, `operator ${L.width}×${L.height}`);
    await until(page, () => window.coopTeleop.role === 'operator', null, 'the operator role');
    const m = await page.evaluate(() => {
      const b = document.getElementById('loc-badge');
      const r = b.getBoundingClientRect();
      return { badge: [r.x, r.y, r.width, r.height], text: b.innerText.trim(), clipped: b.scrollWidth > b.clientWidth + 1, inner: [innerWidth, innerHeight], sw: document.documentElement.scrollWidth };
    });
    const [x, y, w, bh] = m.badge;
    check(w > 0 && x >= 0 && y >= 0 && x + w <= m.inner[0] + 0.5 && y + bh <= m.inner[1] + 0.5, `the badge on screen (${JSON.stringify(m)})`);
    check(m.sw <= m.inner[0], `no horizontal overflow with the badge (${m.sw} in ${m.inner[0]})`);
    check(!m.clipped && /^ODOM(ETRY)?$/.test(m.text), `the badge's text "${m.text}" fits it`);
    if (L.touch) check(w >= 44 && bh >= 44, `the badge is a 44 px touch target (${Math.round(w)}×${Math.round(bh)})`);
    await ask(page, '#loc-badge');
    await page.screenshot({ path: join(artifacts, `odometry-${L.width}x${L.height}.png`) });
    await page.click('#anchor-cancel');
    log(`${L.width}×${L.height}: the badge "${m.text}" on screen${L.touch ? ', ≥ 44 px' : ''}, it asks to re-anchor`);
    await ctx.close();
  }

  h.step = 'the question closes with the operator role';
  const first = await open(browser, { width: 1280, height: 800, touch: false }, `${base}/?token=${encodeURIComponent(token)}&takeover=1`, 'operator A');
  await until(first.page, () => window.coopTeleop.role === 'operator', null, 'the operator role');
  await ask(first.page, '#loc-badge');
  const second = await open(browser, { width: 1280, height: 800, touch: false }, `${base}/?token=${encodeURIComponent(token)}&takeover=1`, 'operator B');
  await until(second.page, () => window.coopTeleop.role === 'operator', null, 'the takeover');
  await until(first.page, () => window.coopTeleop.role === 'observer' && document.getElementById('confirm').hidden, null, 'the old operator\'s question to close');
  await second.ctx.close();
  await first.ctx.close();
  log('taken over while asking: the old operator\'s question closed');

  h.step = 'console';
  check(errors.length === 0, `console errors: ${errors.join(' | ')}`);
}, 'odometry console: all checks passed', 'FAILED — ');
