// panel.mjs — browser checks of the plot and event panel and the record toggle (dock.js,
// plots.js, events.js, record.js), run by browser.mjs against its servers: the plot draws a
// moving series while the operator drives (the uPlot instance's data grows, its canvas has
// series pixels that change), presets switch, pause holds the shown data while the stream keeps
// buffering, the CSV export (the real download) has the names and units and the values of the
// states the page received, a replay-like jump in time restarts the buffer, the record toggle
// starts and stops a recording (the file appears in the server's record directory) and every
// page shows it, the event panel shows the deadman and mode events this test causes (filtered
// by level), observers get plots and events but no toggle; and, per layout, the panel open and
// closed keeps the deadman, the sticks and the e-stop on screen and uncovered.

import { existsSync, readFileSync, statSync } from 'node:fs';
import { basename, join } from 'node:path';

/** Colours of the series pixels (plots.js PALETTE, first entries). */
const SERIES_RGB = [[0x22, 0xd3, 0xee], [0xff, 0x8a, 0x3d], [0xa3, 0xe6, 0x35], [0xc0, 0x84, 0xfc], [0xf4, 0x72, 0xb6], [0xfa, 0xcc, 0x15]];

/** Series pixels of the uPlot canvas: how many, and a signature of where they are. */
function canvasSeries(rgbs) {
  const u = window.coopTeleop.dock.plots.u;
  const c = u.ctx.canvas;
  const d = u.ctx.getImageData(0, 0, c.width, c.height).data;
  let count = 0; let sig = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (d[i + 3] < 200) continue;
    if (rgbs.some(([r, g, b]) => Math.abs(d[i] - r) < 24 && Math.abs(d[i + 1] - g) < 24 && Math.abs(d[i + 2] - b) < 24)) {
      count += 1;
      sig = (sig * 31 + i) % 2147483647;
    }
  }
  return { count, sig, painted: d.some((v, i) => i % 4 === 3 && v > 0) };
}

/** Parses the CSV the panel writes (no quoted fields in these presets' names). */
function parseCsv(text) {
  const lines = text.trim().split('\n');
  return { head: lines[0].split(','), rows: lines.slice(1).map((l) => l.split(',')) };
}

/**
 * @param {object} h the harness of browser.mjs: browser, base, token, recordDir, artifacts,
 *   check, until, log, setStep, sleep, operate, watchConsole
 */
export async function panelChecks(h) {
  const { browser, base, recordDir, check, until, log, setStep, sleep, operate, watchConsole } = h;
  const ctx = await browser.newContext({ viewport: { width: 1280, height: 860 } });
  setStep('panel: operator opens the plot panel');
  const op = await operate(ctx, base, 'panel operator', true);
  // Every state this page receives, by time (what the plot panel buffers).
  await op.evaluate(() => {
    window.__states = new Map();
    window.coopTeleop.conn.addEventListener('state', (e) => {
      window.__states.set(e.detail.time, e.detail);
      if (window.__states.size > 20000) window.__states.delete(window.__states.keys().next().value);
    });
    // From here on the buffer and the capture hold the same states.
    window.coopTeleop.dock.plots.ring.clear();
  });
  const obsCtx = await browser.newContext({ viewport: { width: 1100, height: 760 } });
  const obs = await obsCtx.newPage();
  watchConsole(obs, 'panel observer');
  await obs.goto(`${base}/`);
  await until(obs, () => window.coopTeleop?.role === 'observer' && window.coopTeleop.state, null, 'the panel observer to connect');
  const hello = await op.evaluate(() => window.coopTeleop.hello);
  const arms = hello.system.units.filter((u) => u.arm).map((u) => u.arm.id);
  const bases = hello.system.units.filter((u) => u.base).map((u) => u.base.id);
  // A state's robots are its units, by unit id.
  const unitOf = Object.fromEntries(hello.system.units.flatMap((u) => [u.arm?.id, u.base?.id].filter(Boolean).map((p) => [p, u.id])));

  check(await op.evaluate(() => document.querySelector('#dock').dataset.open === 'false' && document.querySelector('#dock-plots').hidden), 'the panel starts closed');
  await op.keyboard.press('KeyP');
  await until(op, () => document.querySelector('#dock').dataset.open === 'true' && !document.querySelector('#dock-plots').hidden && window.coopTeleop.dock.plots.u, null, 'P to open the plot panel');
  const labels = await op.evaluate(() => window.coopTeleop.dock.plots.u.series.slice(1).map((s) => s.label));
  const eeLabels = arms.flatMap((a) => ['x', 'y', 'z'].map((k) => `${a} ${k}`));
  check(JSON.stringify(labels) === JSON.stringify(eeLabels), `the EE preset's series are named by part (${labels.join(', ')})`);
  const axisLabels = await op.evaluate(() => window.coopTeleop.dock.plots.u.axes.map((a) => a.label));
  check(axisLabels[0] === 'time (s)' && axisLabels[1] === 'm', `axes "time (s)" and "m" (${axisLabels.join(', ')})`);

  setStep('panel: the plot draws a moving series while the operator drives');
  const tick0 = (await op.evaluate(() => window.coopTeleop.state.tick));
  await op.keyboard.press('Digit1');
  await until(op, () => window.coopTeleop.state.mode.group === 1, null, 'group 1');
  await op.keyboard.press('Digit4');
  await until(op, () => window.coopTeleop.state.mode.group === 4 && window.coopTeleop.state.object?.held, null, 'group 4 holding the object');
  await sleep(300);
  const before = await op.evaluate(() => window.coopTeleop.dock.plots.u.data[0].length);
  const px0 = await op.evaluate(canvasSeries, SERIES_RGB);
  await op.keyboard.down('Space');
  await op.keyboard.down('KeyW');
  await until(op, () => window.coopTeleop.state.safety.active && window.coopTeleop.state.motion.active, null, 'motion in group 4');
  const sigs = [px0.sig];
  for (let k = 0; k < 4; k += 1) {
    await sleep(350);
    sigs.push((await op.evaluate(canvasSeries, SERIES_RGB)).sig);
  }
  await op.keyboard.up('KeyW');
  await op.keyboard.up('Space');
  const drawn = await op.evaluate(() => {
    const u = window.coopTeleop.dock.plots.u;
    const x = u.data[1].filter((v) => v !== null);
    return { n: u.data[0].length, span: Math.max(...x) - Math.min(...x), draws: window.coopTeleop.dock.plots.drawn };
  });
  const px1 = await op.evaluate(canvasSeries, SERIES_RGB);
  check(drawn.n > before, `the plot's data grows (${before} → ${drawn.n} samples)`);
  check(drawn.span > 0.02, `husky.arm x moves in the plot (span ${drawn.span.toFixed(3)} m)`);
  check(px1.count > 200, `the canvas has series pixels (${px1.count})`);
  check(new Set(sigs).size >= 3, `the series pixels change while driving (${new Set(sigs).size} different frames of ${sigs.length})`);
  log(`plot: ${before} → ${drawn.n} samples, husky.arm x span ${drawn.span.toFixed(3)} m, ${px1.count} series pixels, ${new Set(sigs).size}/${sigs.length} frames differ, ${drawn.draws} redraws`);

  setStep('panel: pause holds the shown data while the stream keeps buffering');
  await op.click('#plot-pause');
  const p0 = await op.evaluate(() => { const p = window.coopTeleop.dock.plots; return { last: p.u.data[0].at(-1), n: p.u.data[0].length, ring: p.ring.latest() }; });
  await sleep(800);
  const p1 = await op.evaluate(() => { const p = window.coopTeleop.dock.plots; return { last: p.u.data[0].at(-1), n: p.u.data[0].length, ring: p.ring.latest(), note: document.querySelector('#plot-note').textContent, btn: document.querySelector('#plot-pause').textContent }; });
  check(p1.last === p0.last && p1.n === p0.n, `paused, the shown data does not advance (last sample ${p0.last} → ${p1.last})`);
  check(p1.ring > p0.ring + 0.3, `paused, the buffer keeps filling (${p0.ring} → ${p1.ring})`);
  check(/PAUSED/.test(p1.note) && p1.btn === 'Resume', `the panel says it is paused (${p1.note}, button "${p1.btn}")`);

  setStep('panel: CSV export of the shown window (download)');
  const [download] = await Promise.all([op.waitForEvent('download'), op.click('#plot-csv')]);
  check(/^coop-ee-30s\.csv$/.test(download.suggestedFilename()), `the file is named by preset and window (${download.suggestedFilename()})`);
  const csvText = readFileSync(await download.path(), 'utf8');
  const { head, rows } = parseCsv(csvText);
  check(JSON.stringify(head) === JSON.stringify(['time (s)', ...eeLabels.map((l) => `${l} (m)`)]), `the CSV header names every series with its unit (${head.join(',')})`);
  check(rows.length === p1.n, `one CSV row per shown sample (${rows.length} rows, ${p1.n} shown)`);
  const wrongEe = await op.evaluate(({ rows, arms, unitOf }) => {
    const bad = [];
    for (const r of rows) {
      const s = window.__states.get(Number(r[0]));
      if (!s) { bad.push(`no state at time ${r[0]}`); continue; }
      arms.forEach((a, i) => {
        const ee = s.robots.find((x) => x.id === unitOf[a]).arm.ee.p;
        for (let k = 0; k < 3; k += 1) if (Number(r[1 + 3 * i + k]) !== ee[k]) bad.push(`${r[0]} ${a}[${k}]: csv ${r[1 + 3 * i + k]}, state ${ee[k]}`);
      });
    }
    return bad;
  }, { rows, arms, unitOf });
  check(wrongEe.length === 0, `every CSV value is the state's (${wrongEe.slice(0, 3).join('; ')})`);
  const times = rows.map((r) => Number(r[0]));
  check(times.every((t, i) => i === 0 || t > times[i - 1]) && times.at(-1) - times[0] <= 30, `times in seconds, increasing, within the 30 s window (${times[0]} … ${times.at(-1)})`);
  log(`CSV: ${rows.length} rows × ${head.length} columns, header "${head.slice(0, 3).join(',')}…", every value the state's`);

  setStep('panel: presets switch (bases and their difference, strain with the hello thresholds)');
  await op.selectOption('#plot-preset', 'bases');
  const baseLabels = [...bases.flatMap((b) => [`${b} x`, `${b} y`]), ...bases.slice(1).flatMap((b) => [`${b} − ${bases[0]} x`, `${b} − ${bases[0]} y`])];
  const gotBases = await op.evaluate(() => window.coopTeleop.dock.plots.u.series.slice(1).map((s) => s.label));
  check(JSON.stringify([...gotBases].sort()) === JSON.stringify([...baseLabels].sort()), `the bases preset: ${gotBases.join(', ')}`);
  const basesCsv = parseCsv(await op.evaluate(() => window.coopTeleop.dock.plots.csv()));
  const diffCol = basesCsv.head.indexOf(`${bases[1]} − ${bases[0]} x (m)`);
  const wrongDiff = await op.evaluate(({ rows, col, bases, unitOf }) => rows.filter((r) => {
    const s = window.__states.get(Number(r[0]));
    const p = (id) => s.robots.find((x) => x.id === unitOf[id]).base.pose.p;
    return Math.abs(Number(r[col]) - (p(bases[1])[0] - p(bases[0])[0])) > 1e-12;
  }).length, { rows: basesCsv.rows, col: diffCol, bases, unitOf });
  check(diffCol > 0 && wrongDiff === 0 && basesCsv.rows.length > 0, `the difference column is ${bases[1]} − ${bases[0]} of each state (${wrongDiff} wrong of ${basesCsv.rows.length})`);
  await op.selectOption('#plot-preset', 'strain');
  const strainCsv = parseCsv(await op.evaluate(() => window.coopTeleop.dock.plots.csv()));
  const warnCol = strainCsv.head.indexOf('strain warn threshold (m)');
  check(warnCol > 0 && strainCsv.rows.every((r) => Number(r[warnCol]) === hello.control.strain.warn_m), `the strain preset draws the warning threshold from hello (${hello.control.strain.warn_m} m)`);
  await op.selectOption('#plot-preset', 'ee');
  await op.click('#plot-pause');
  await until(op, (t) => window.coopTeleop.dock.plots.u.data[0].at(-1) > t, p1.last, 'resume to show new data');
  log(`presets: bases (${gotBases.length} series, difference checked), strain (warn ${hello.control.strain.warn_m} m); resumed`);

  setStep('panel: a jump in time (a replay seek) restarts the buffer');
  const restart = await op.evaluate(async () => {
    const m = await import('/js/series.js');
    const ch = [{ key: 'v', label: 'v', unit: 'm', get: (s) => s.v }];
    const r = new m.SampleRing(ch, 5);
    const push = (time, v) => r.push({ time, v });
    for (let i = 0; i < 7; i += 1) push(10 + i * 0.1, i);
    const full = [r.length, r.oldest()];
    push(10.55, 99); // back in time
    const back = [r.length, r.restarts];
    push(12, 1); // a jump of more than 1 s
    const jump = [r.length, r.restarts, r.window(10, [0])];
    const roll = m.eulerZYX([Math.sin(0.15), 0, 0, Math.cos(0.15)]);
    const yaw = m.eulerZYX([0, 0, Math.sin(-1.4), Math.cos(-1.4)]);
    return { full, back, jump, roll, yaw };
  });
  const near = (a, b) => a.every((v, i) => Math.abs(v - b[i]) < 1e-12);
  check(near(restart.roll, [0.3, 0, 0]) && near(restart.yaw, [0, 0, -2.8]), `object angles from the quaternion by atan2 (roll ${restart.roll}, yaw ${restart.yaw})`);
  check(restart.full[0] === 5 && Math.abs(restart.full[1] - 10.2) < 1e-9, `the ring is bounded and drops the oldest (${JSON.stringify(restart.full)})`);
  check(restart.back[0] === 1 && restart.back[1] === 1 && restart.jump[0] === 1 && restart.jump[1] === 2, `time going back or jumping restarts it (${JSON.stringify(restart)})`);

  setStep('panel: the record toggle starts and stops a recording');
  check(await obs.evaluate(() => !document.querySelector('#btn-record') && !!document.querySelector('#rec')), 'the observer sees the indicator but no record toggle');
  check((await op.textContent('#rec-label')) === 'REC off', 'not recording at first');
  await op.click('#btn-record');
  await until(op, () => window.coopTeleop.state.record.active && document.querySelector('#rec-label').textContent === 'REC' && document.querySelector('#btn-record').textContent === 'Stop rec', null, 'the recording to start and the indicator to say REC');
  await until(obs, () => document.querySelector('#rec').dataset.active === 'true' && /\.mcap$/.test(document.querySelector('#rec-file').textContent), null, 'the observer to see REC and the file');
  const rec = await op.evaluate(() => window.coopTeleop.state.record);
  const file = join(recordDir, basename(rec.file));
  check(existsSync(file), `the recording is written in the server's record directory (${file})`);
  await until(op, () => window.coopTeleop.state.record.messages > 100 && /\d+ msgs/.test(document.querySelector('#rec-msgs').textContent), null, 'messages to be counted');
  const dropsShown = await op.textContent('#rec-drops');
  check(dropsShown === `${(await op.evaluate(() => window.coopTeleop.state.record.dropped))} dropped` || /^\d+ dropped$/.test(dropsShown), `the drops are shown (${dropsShown})`);
  await op.keyboard.press('KeyM');
  await until(op, () => !window.coopTeleop.state.record.active && document.querySelector('#rec-label').textContent === 'REC off', null, 'M to stop the recording');
  await until(obs, () => document.querySelector('#rec').dataset.active === 'false', null, 'the observer to see it stopped');
  check(statSync(file).size > 1000, `the stopped recording has a body (${statSync(file).size} bytes)`);
  log(`record: started by the button (${basename(rec.file)}), seen by the observer, stopped by M (${statSync(file).size} bytes)`);

  setStep('panel: the event panel shows the deadman and mode events of this test');
  await op.keyboard.press('KeyL');
  await until(op, () => !document.querySelector('#dock-events').hidden, null, 'L to show the events tab');
  const evs = await op.evaluate((t0) => [...document.querySelectorAll('#ev-list .ev-row')].map((r) => ({ kind: r.dataset.kind, level: r.dataset.level, tick: Number(r.querySelector('.ev-tick').textContent.slice(1)), text: r.textContent })).filter((e) => e.tick >= t0 || e.kind === 'recording'), tick0);
  // Group 1 may have been the mode already; group 4 was entered from it.
  check(evs.some((e) => e.kind === 'mode' && /group 4/.test(e.text)), `the change to group 4 is listed (${evs.filter((e) => e.kind === 'mode').map((e) => e.text).join(' | ')})`);
  check(evs.some((e) => e.kind === 'deadman' && /pressed/.test(e.text)) && evs.some((e) => e.kind === 'deadman' && /released/.test(e.text)), 'the deadman press and release are listed');
  check(evs.some((e) => e.kind === 'recording' && /recording to/.test(e.text)) && evs.some((e) => e.kind === 'recording' && /stopped/.test(e.text)), 'the recording start and stop are listed');
  const order = evs.filter((e) => e.tick > 0).map((e) => e.tick);
  check(order.every((t, i) => i === 0 || t <= order[i - 1]), 'newest first');
  await op.click('.ev-filter[data-level="info"]');
  const shownLevels = await op.evaluate(() => [...new Set([...document.querySelectorAll('#ev-list .ev-row')].map((r) => r.dataset.level))]);
  check(!shownLevels.includes('info'), `the info filter hides info events (levels shown: ${shownLevels.join(', ') || 'none'})`);
  await op.click('.ev-filter[data-level="info"]');
  const obsEvents = await obs.evaluate(() => { window.coopTeleop.dock.select('events'); return [...document.querySelectorAll('#ev-list .ev-row')].map((r) => r.dataset.kind); });
  check(obsEvents.includes('deadman') && obsEvents.includes('mode') && obsEvents.includes('recording'), `the observer's event panel lists them too (${obsEvents.length} events)`);
  log(`events: ${evs.length} since the test began (mode, deadman, recording), newest first; filter by level; the observer sees them`);

  setStep('panel: the observer plots too');
  await obs.click('#dock-tab-plots');
  await until(obs, () => window.coopTeleop.dock.plots.u?.data[0].length > 10 && !document.querySelector('#dock-plots').hidden, null, 'the observer plot to fill');
  const o0 = await obs.evaluate(() => window.coopTeleop.dock.plots.u.data[0].at(-1));
  await until(obs, (t) => window.coopTeleop.dock.plots.u.data[0].at(-1) > t, o0, 'the observer plot to advance');
  check(await obs.evaluate(() => document.querySelectorAll('[data-control]').length === 0), 'still no controls on the observer page');
  log('observer: plots advance, events listed, no record toggle');
  await ctx.close();
  await obsCtx.close();
}

/**
 * One layout, already operating: the panel open on each tab, then closed. The 3D view keeps
 * its box (the drawer is inside it), the deadman, the sticks and the e-stop stay on screen and
 * uncovered (the element at each centre is the control), no overflow, touch targets of 44 px;
 * closed, the tab bar overlaps neither the view's toolbar nor a deck control.
 */
export async function panelLayout(page, L, h) {
  const { check, until, sleep, artifacts } = h;
  const measure = () => page.evaluate(() => {
    const box = (n) => { if (!n) return null; const r = n.getBoundingClientRect(); return { x: r.x, y: r.y, w: r.width, h: r.height }; };
    const uncovered = (sel) => {
      const n = document.querySelector(sel);
      if (!n) return null;
      const r = n.getBoundingClientRect();
      const at = document.elementFromPoint(r.x + r.width / 2, r.y + r.height / 2);
      return Boolean(at && (at === n || n.contains(at)));
    };
    const small = [...document.querySelectorAll('#dock button, #dock select')].filter((n) => n.offsetParent !== null)
      .map((n) => { const r = n.getBoundingClientRect(); return { id: n.id || n.textContent.trim().slice(0, 12), w: Math.round(r.width), h: Math.round(r.height) }; })
      .filter((r) => r.w < 44 || r.h < 44);
    const overlap = (a, b) => a && b && a.x < b.x + b.w && b.x < a.x + a.w && a.y < b.y + b.h && b.y < a.y + a.h;
    const bar = box(document.querySelector('.dock-bar'));
    return {
      scroll: [document.documentElement.scrollWidth, document.documentElement.scrollHeight], inner: [innerWidth, innerHeight],
      view: box(document.querySelector('#view')), dock: box(document.querySelector('#dock')),
      clear: Object.fromEntries(['#btn-deadman', '#btn-estop', '#stick-left .stick-base', '#stick-right .stick-base'].map((s) => [s, uncovered(s)])),
      small, barOverTools: overlap(bar, box(document.querySelector('#view-tools'))),
    };
  });
  const closed = await measure();
  check(!closed.barOverTools, `closed, the tab bar keeps clear of the view's toolbar (${JSON.stringify(closed.dock)})`);
  if (L.touch) check(closed.small.length === 0, `closed, the panel's touch targets are 44 px (smaller: ${JSON.stringify(closed.small)})`);
  for (const tab of ['plots', 'events']) {
    await page.click(`#dock-tab-${tab}`);
    await until(page, (t) => document.querySelector('#dock').dataset.open === 'true' && !document.querySelector(`#dock-${t}`).hidden, tab, `the ${tab} tab open`);
    if (tab === 'plots') await until(page, () => window.coopTeleop.dock.plots.u?.data[0].length > 0, null, 'the plot to draw');
    await sleep(250);
    const m = await measure();
    const [iw, ih] = m.inner;
    check(m.scroll[0] <= iw && m.scroll[1] <= ih, `${tab} open: no overflow (page ${m.scroll.join('×')} in ${iw}×${ih})`);
    check(Math.abs(m.view.h - closed.view.h) < 1 && m.dock.y >= m.view.y - 0.5 && m.dock.y + m.dock.h <= m.view.y + m.view.h + 0.5, `${tab} open: the drawer stays inside the 3D view, whose box is unchanged (${JSON.stringify({ view: m.view, dock: m.dock })})`);
    check(m.view.h >= L.view * ih, `${tab} open: the view keeps ${L.view * 100} % of the height`);
    check(Object.values(m.clear).every(Boolean), `${tab} open: the deadman, the e-stop and the sticks are not covered (${JSON.stringify(m.clear)})`);
    if (L.touch) check(m.small.length === 0, `${tab} open: touch targets of at least 44 px (smaller: ${JSON.stringify(m.small)})`);
    if (tab === 'plots') await page.screenshot({ path: join(artifacts, `layout-${L.width}x${L.height}-plots.png`) });
  }
  await page.click('#dock-tab-events'); // the open tab's button closes the drawer
  await until(page, () => document.querySelector('#dock').dataset.open === 'false', null, 'the panel to close');
}
