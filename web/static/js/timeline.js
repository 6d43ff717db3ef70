// timeline.js — the replay's timeline (`coop-teleop replay FILE`), shown only when `hello.replay`
// says the console is a replay: play/pause, the speed, a seek bar with the recorded events marked
// on it (coloured by level, their time and words on hover, a click seeks there), the current
// time and the duration. Keys: Space plays and pauses (a replay has no deadman), ← / → seek 1 s
// (Shift: 10 s), Home / End go to either end. Everything it knows comes from the server: the
// recording's span and the speed range from `hello.replay`, the cursor from `playback`
// messages, the events from `GET /api/events`. The 3D view and the panels follow the streamed
// states by themselves; a seek makes `state.time` jump, and the plots start over on that.

import { el, setText, toast } from './ui.js';

/** Speeds offered (those inside hello.replay's range). */
const SPEEDS = [0.1, 0.25, 0.5, 1, 2, 4, 10];
/** Seeks while dragging, at most this often (ms). */
const DRAG_SEEK_MS = 100;

const CSS = `
#timeline { grid-area: deck; background: #070a11; border-top: 1px solid var(--line); padding: 8px 16px 10px; }
#timeline[hidden] { display: none; }
.tl-row { display: grid; grid-template-columns: auto auto minmax(0, 1fr) auto; gap: 12px; align-items: center; }
.tl-play { min-width: 96px; min-height: 44px; font-weight: 700; }
.tl-speed { min-height: 44px; background: var(--panel-2); color: var(--text); border: 1px solid var(--line); border-radius: 8px; padding: 0 8px; font: inherit; }
.tl-track { position: relative; min-width: 0; padding-bottom: 14px; }
.tl-seek { width: 100%; min-height: 30px; margin: 0; accent-color: var(--target); cursor: pointer; }
.tl-marks { position: absolute; left: 8px; right: 8px; bottom: 0; height: 12px; }
.tl-mark { position: absolute; top: 0; width: 4px; height: 12px; margin-left: -2px; border: 0; padding: 0; border-radius: 1px; cursor: pointer; background: var(--muted); }
.tl-mark[data-level="warning"] { background: var(--warn); }
.tl-mark[data-level="error"] { background: var(--danger); }
.tl-time { font-family: var(--mono); font-variant-numeric: tabular-nums; white-space: nowrap; }
.tl-file { color: var(--muted); font-size: 12px; overflow: hidden; text-overflow: ellipsis; white-space: nowrap; margin-top: 2px; }
@media (max-width: 640px) {
  #timeline { padding: 6px 8px; }
  .tl-row { grid-template-columns: auto auto minmax(0, 1fr); grid-template-areas: "play speed time" "track track track"; gap: 6px 8px; }
  .tl-play { grid-area: play; } .tl-speed { grid-area: speed; } .tl-time { grid-area: time; justify-self: end; } .tl-track { grid-area: track; }
}
`;

function isTyping(target) {
  if (!(target instanceof Element)) return false;
  return target.tagName === 'TEXTAREA' || target.tagName === 'SELECT'
    || (target.tagName === 'INPUT' && !['range', 'checkbox', 'radio', 'button'].includes(target.type))
    || target.isContentEditable;
}

export class Timeline {
  /** @param {EventTarget & {send:(m:object)=>boolean}} conn the link (hello, playback events) */
  constructor(conn) {
    this.conn = conn;
    this.replay = null;
    this.status = null;
    this.dragging = false;
    this.lastDragSeek = 0;
    this.root = null;
    conn.addEventListener('hello', (e) => this.setHello(e.detail));
    conn.addEventListener('playback', (e) => this.update(e.detail));
    window.addEventListener('keydown', (e) => this.onKey(e), true);
    // Space on a focused button would click it again on keyup: the timeline owns Space.
    window.addEventListener('keyup', (e) => { if (this.replay && e.code === 'Space' && !isTyping(e.target)) e.preventDefault(); }, true);
  }

  /** Shows the timeline for a replay's hello; hides it for a live one. */
  setHello(hello) {
    const r = hello?.replay ?? null;
    this.replay = r;
    document.body.dataset.replay = r ? 'true' : '';
    if (!r) { if (this.root) this.root.hidden = true; return; }
    if (!this.root) this.build();
    this.root.hidden = false;
    const speeds = SPEEDS.filter((s) => s >= r.min_speed && s <= r.max_speed);
    this.speed.replaceChildren(...speeds.map((s) => el('option', { value: String(s) }, `${s}×`)));
    this.speed.value = '1';
    Object.assign(this.seek, { min: String(r.start), max: String(r.end), step: 'any', value: String(r.start) });
    setText(this.file, `Replay of ${r.file}${r.truncated ? ' (unfinished file: up to its last whole chunk)' : ''} · ${r.ticks} ticks, ${r.events} events`);
    this.loadEvents();
    this.showTime(r.start);
  }

  build() {
    if (!document.getElementById('timeline-css')) document.head.append(el('style', { id: 'timeline-css' }, CSS));
    this.play = el('button', { type: 'button', class: 'btn btn-primary tl-play', id: 'tl-play', on: { click: () => this.toggle() } }, '▶ Play');
    this.speed = el('select', { class: 'tl-speed', id: 'tl-speed', title: 'Playback speed', on: { change: () => this.send({ type: 'speed', speed: Number(this.speed.value) }) } });
    this.seek = el('input', {
      type: 'range', class: 'tl-seek', id: 'tl-seek', 'aria-label': 'Playback position',
      on: {
        pointerdown: () => { this.dragging = true; },
        input: () => this.dragSeek(),
        change: () => { this.dragging = false; this.seekTo(Number(this.seek.value)); },
      },
    });
    this.marks = el('div', { class: 'tl-marks', id: 'tl-marks' });
    this.time = el('span', { class: 'tl-time', id: 'tl-time' });
    this.file = el('div', { class: 'tl-file', id: 'tl-file' });
    this.root = el('footer', { id: 'timeline', 'aria-label': 'Replay timeline' },
      el('div', { class: 'tl-row' }, this.play, this.speed, el('div', { class: 'tl-track' }, this.seek, this.marks), this.time),
      this.file);
    document.body.append(this.root);
  }

  send(msg) {
    if (!this.conn.send(msg)) toast('Not connected: the replay did not get that', 'warn');
  }

  toggle() { this.send({ type: this.status?.playing ? 'pause' : 'play' }); }

  seekTo(t) {
    if (!this.replay) return;
    const time = Math.min(this.replay.end, Math.max(this.replay.start, t));
    this.send({ type: 'seek', time });
    // Until the server's `playback` says so, the cursor is where it was asked to be: a key
    // pressed right after a click seeks from there, not from the old position.
    if (this.status) this.status = { ...this.status, time };
    this.showTime(time);
  }

  dragSeek() {
    const now = performance.now();
    this.showTime(Number(this.seek.value));
    if (now - this.lastDragSeek < DRAG_SEEK_MS) return;
    this.lastDragSeek = now;
    this.seekTo(Number(this.seek.value));
  }

  /** A `playback` message: the cursor. */
  update(p) {
    this.status = p;
    if (!this.root) return;
    setText(this.play, p.playing ? '❚❚ Pause' : '▶ Play');
    this.play.dataset.playing = String(p.playing);
    if (String(p.speed) !== this.speed.value && [...this.speed.options].some((o) => o.value === String(p.speed))) this.speed.value = String(p.speed);
    if (!this.dragging) {
      this.seek.value = String(p.time);
      this.showTime(p.time);
    }
  }

  showTime(t) {
    const r = this.replay;
    if (!r) return;
    setText(this.time, `${(t - r.start).toFixed(1)} s / ${r.duration.toFixed(1)} s`);
  }

  async loadEvents() {
    const r = this.replay;
    let events = [];
    try {
      const res = await fetch('/api/events', { cache: 'no-store' });
      events = (await res.json()).events ?? [];
    } catch {
      toast('The recorded events could not be loaded: the timeline shows none', 'warn');
    }
    if (this.replay !== r) return;
    const span = Math.max(r.end - r.start, 1e-9);
    this.marks.replaceChildren(...events.map((e) => el('button', {
      type: 'button', class: 'tl-mark', dataset: { level: e.level, kind: e.kind },
      title: `${(e.time - r.start).toFixed(1)} s · ${e.kind.replace(/_/g, ' ')}: ${e.message}`,
      'aria-label': `${e.kind} at ${(e.time - r.start).toFixed(1)} s`,
      style: `left: ${(100 * (e.time - r.start) / span).toFixed(3)}%`,
      on: { click: () => this.seekTo(e.time) },
    })));
  }

  onKey(e) {
    if (!this.replay || e.ctrlKey || e.metaKey || e.altKey || isTyping(e.target)) return;
    const now = this.status?.time ?? this.replay.start;
    const step = e.shiftKey ? 10 : 1;
    switch (e.code) {
      case 'Space': if (!e.repeat) this.toggle(); break;
      case 'ArrowLeft': this.seekTo(now - step); break;
      case 'ArrowRight': this.seekTo(now + step); break;
      case 'Home': this.seekTo(this.replay.start); break;
      case 'End': this.seekTo(this.replay.end); break;
      default: return;
    }
    e.preventDefault();
  }
}
