// plots.js — the plot panel: live time plots of the `state` stream with uPlot (vendored in
// web/vendor/uplot/), one preset at a time (series.js: the paper's figure types), over a
// selectable window, pausable (the stream keeps buffering meanwhile), with a CSV export of what
// is shown. It redraws at most 10 times a second and only while it is visible, so it never
// competes with the 3D view; the ring keeps the last five minutes whatever is shown.

import uPlot from 'uplot';
import { el, setText, toast } from './ui.js';
import { rule } from './rules.js';
import { PRESETS, SampleRing, WINDOWS_S, channelsFor, toCsv } from './series.js';

/** Fastest redraw, ms (10 Hz). */
const REDRAW_MS = 100;
const PALETTE = ['#22d3ee', '#ff8a3d', '#a3e635', '#c084fc', '#f472b6', '#facc15', '#60a5fa', '#34d399', '#fb7185', '#e2e8f0'];
const THRESHOLD_COLOUR = { warn: '#fbbf24', freeze: '#ff4d5e' };
const AXIS = { stroke: '#8b97ae', grid: { stroke: '#243049', width: 1 }, ticks: { stroke: '#243049', width: 1 }, font: '12px system-ui, sans-serif', labelFont: '12px system-ui, sans-serif' };

export class PlotPanel {
  /**
   * @param {HTMLElement} root the pane to draw in
   * @param {() => boolean} shown whether the pane is on screen (the dock open on this tab)
   */
  constructor(root, shown) {
    this.root = root;
    this.shown = shown;
    this.preset = PRESETS[0].id;
    this.windowS = 30;
    this.paused = false;
    this.pausedAt = null;
    this.ring = null;
    this.channels = [];
    this.u = null;
    this.dirty = false;
    this.drawn = 0;
    this.systemKey = '';

    const presetSel = el('select', { id: 'plot-preset', 'aria-label': 'Plot preset', on: { change: () => this.setPreset(presetSel.value) } },
      ...PRESETS.map((p) => el('option', { value: p.id, text: p.name })));
    const windowSel = el('select', { id: 'plot-window', 'aria-label': 'Time window', on: { change: () => this.setWindow(Number(windowSel.value)) } },
      ...WINDOWS_S.map((w) => el('option', { value: String(w), text: `${w} s`, selected: w === this.windowS })));
    this.pauseBtn = el('button', { type: 'button', class: 'btn btn-small', id: 'plot-pause', 'aria-pressed': 'false', on: { click: () => this.setPaused(!this.paused) } }, 'Pause');
    const csvBtn = el('button', { type: 'button', class: 'btn btn-small', id: 'plot-csv', title: 'Download the shown window and preset as CSV', on: { click: () => this.download() } }, 'CSV');
    this.note = el('span', { class: 'plot-note', id: 'plot-note' });
    this.presetSel = presetSel;
    this.windowSel = windowSel;
    this.chart = el('div', { class: 'plot-chart', id: 'plot-chart' });
    root.replaceChildren(el('div', { class: 'plot-tools' }, presetSel, windowSel, this.pauseBtn, csvBtn, this.note), this.chart);

    new ResizeObserver(() => this.resize()).observe(this.chart);
    this.timer = setInterval(() => this.maybeDraw(), REDRAW_MS);
  }

  /** A new system (from `hello`): new channels and an empty buffer when the system changed. */
  setSystem(system) {
    const key = JSON.stringify(system);
    if (key === this.systemKey && this.ring) return;
    this.systemKey = key;
    this.channels = channelsFor(system, { warn_m: rule('control.strain.warn_m'), freeze_m: rule('control.strain.freeze_m') });
    this.ring = new SampleRing(this.channels);
    this.pausedAt = null;
    this.rebuild();
  }

  /** One `state`: buffered always (paused or hidden too); drawn later. */
  push(state) {
    if (!this.ring) return;
    const restarts = this.ring.restarts;
    if (!this.ring.push(state)) return;
    // A restart (replay seek) leaves nothing of the paused window: show the new data.
    if (this.ring.restarts !== restarts && this.paused) this.pausedAt = this.ring.latest();
    if (!this.paused || this.ring.restarts !== restarts) this.dirty = true;
  }

  /** The preset's channels (indices into the ring's channels). */
  indices() {
    const p = PRESETS.find((x) => x.id === this.preset) ?? PRESETS[0];
    const wanted = new Set(p.keys(this.channels).map((c) => c.key));
    return this.channels.map((c, i) => (wanted.has(c.key) ? i : -1)).filter((i) => i >= 0);
  }

  /** The shown window as uPlot data `[times, ...values]`. */
  data() {
    if (!this.ring) return [[]];
    const end = this.paused ? this.pausedAt ?? this.ring.latest() : null;
    return this.ring.window(this.windowS, this.indices(), end);
  }

  /** The CSV of the shown window and preset. */
  csv() {
    return toCsv(this.data(), this.indices().map((i) => this.channels[i]));
  }

  download() {
    const text = this.csv();
    const url = URL.createObjectURL(new Blob([text], { type: 'text/csv' }));
    const a = el('a', { href: url, download: `coop-${this.preset}-${this.windowS}s.csv` });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 1000);
    toast(`CSV: ${text.split('\n').length - 2} samples of "${this.presetSel.selectedOptions[0]?.text}"`, 'info', 2500);
  }

  setPreset(id) {
    if (!PRESETS.some((p) => p.id === id)) return;
    this.preset = id;
    this.presetSel.value = id;
    this.rebuild();
  }

  setWindow(seconds) {
    if (!WINDOWS_S.includes(seconds)) return;
    this.windowS = seconds;
    this.windowSel.value = String(seconds);
    this.dirty = true;
    this.maybeDraw(true);
  }

  setPaused(on) {
    this.paused = on;
    this.pausedAt = on ? this.ring?.latest() ?? null : null;
    this.pauseBtn.setAttribute('aria-pressed', String(on));
    setText(this.pauseBtn, on ? 'Resume' : 'Pause');
    this.dirty = true;
    this.maybeDraw(true);
  }

  /** A new uPlot for the current preset (its series and axes), drawn at once if visible. */
  rebuild() {
    this.u?.destroy();
    this.u = null;
    if (!this.ring) return;
    const chans = this.indices().map((i) => this.channels[i]);
    const units = [...new Set(chans.map((c) => c.unit))];
    let colour = 0;
    const series = [{ label: 'time (s)', value: (u, v) => (v === null ? '—' : v.toFixed(2)) },
      ...chans.map((c) => ({
        label: c.label,
        scale: c.unit,
        stroke: c.threshold ? THRESHOLD_COLOUR[c.threshold] : PALETTE[colour++ % PALETTE.length],
        width: 1.5,
        dash: c.threshold || c.dashed ? [6, 4] : undefined,
        points: { show: false },
        value: (u, v) => (v === null ? '—' : `${Number(v.toPrecision(4))} ${c.unit}`),
      }))];
    const axes = [{ ...AXIS, label: 'time (s)', labelSize: 18, size: 34 },
      ...units.map((unit, k) => ({ ...AXIS, scale: unit, label: unit, labelSize: 18, side: k === 0 ? 3 : 1, size: 58, grid: k === 0 ? AXIS.grid : { show: false } }))];
    const scales = { x: { time: false } };
    for (const unit of units) scales[unit] = { auto: true };
    const { width, height } = this.size();
    this.u = new uPlot({ width, height, series, axes, scales, legend: { show: true, live: true }, cursor: { drag: { x: false, y: false } } }, this.data(), this.chart);
    this.u.root.id = 'plot-uplot';
    this.resize();
    this.dirty = false;
    this.showNote();
  }

  size() {
    const w = Math.max(200, Math.floor(this.chart.clientWidth));
    const legend = this.u?.root.querySelector('.u-legend')?.offsetHeight ?? 0;
    const h = Math.max(80, Math.floor(this.chart.clientHeight - legend - 4));
    return { width: w, height: h };
  }

  resize() {
    if (!this.u || !this.chart.clientWidth) return;
    const s = this.size();
    if (s.width !== this.u.width || s.height !== this.u.height) this.u.setSize(s);
  }

  showNote() {
    const r = this.ring;
    if (!r) return;
    const kept = r.length ? `${(r.latest() - r.oldest()).toFixed(0)} s buffered` : 'no data yet';
    setText(this.note, `${this.paused ? 'PAUSED · ' : ''}${kept}`);
    this.note.dataset.paused = String(this.paused);
  }

  /** Redraws when there is something new, the pane is visible and the page is shown. */
  maybeDraw(force = false) {
    if (!this.u || !this.dirty) return;
    if (!force && (document.hidden || !this.shown())) return;
    if (!this.shown()) return;
    this.dirty = false;
    this.resize();
    this.u.setData(this.data());
    this.drawn += 1;
    this.showNote();
  }

  /** The pane became visible: size and draw now. */
  onShow() {
    this.dirty = true;
    requestAnimationFrame(() => { this.resize(); this.maybeDraw(true); });
  }
}
