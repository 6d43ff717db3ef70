// record.js — the recording's indicator and, for the operator only, its toggle: from
// `state.record` (active, file, messages written, ticks dropped — drops in the warning colour)
// for everyone; the toggle sends `{"type":"record","on":…}`. A refusal (an `error` frame) or a
// recording that could not start (an error `recording` event) is shown beside it.

import { el, setClass, setText } from './ui.js';

/** How long after a `record` request an `error` frame is taken as its answer, ms. */
const ANSWER_MS = 3000;

const basename = (path) => String(path).split(/[\\/]/).pop();

export class RecordBox {
  /**
   * @param {HTMLElement} root where the indicator goes
   * @param {(msg: object) => boolean} send sends a message as the operator (false: not sent)
   */
  constructor(root, send) {
    this.root = root;
    this.send = send;
    this.operator = false;
    this.active = false;
    this.askedAt = -Infinity;
    this.dot = el('span', { class: 'rec-dot', 'aria-hidden': 'true' });
    this.label = el('span', { class: 'rec-label', id: 'rec-label', text: 'REC off' });
    this.file = el('span', { class: 'rec-file', id: 'rec-file' });
    this.msgs = el('span', { class: 'rec-msgs', id: 'rec-msgs' });
    this.drops = el('span', { class: 'rec-drops', id: 'rec-drops' });
    this.problem = el('span', { class: 'rec-problem', id: 'rec-problem', role: 'status' });
    this.button = el('button', {
      type: 'button', class: 'btn btn-small rec-toggle', id: 'btn-record', 'data-control': 'record', title: 'Start or stop recording the session to MCAP (M)',
      on: { click: () => this.toggle() },
    }, 'Record');
    this.box = el('div', { class: 'rec', id: 'rec', dataset: { active: 'false' } }, this.dot, this.label, this.file, this.msgs, this.drops, this.problem);
    root.replaceChildren(this.box);
  }

  /** The operator gets the toggle; observers see the indicator only. */
  setOperator(op) {
    this.operator = op;
    if (op && !this.button.isConnected) this.box.append(this.button);
    if (!op) this.button.remove();
  }

  /** Starts recording when stopped, stops it when recording (operator only). */
  toggle() {
    if (!this.operator) return;
    const on = !this.active;
    if (this.send({ type: 'record', on })) {
      this.askedAt = performance.now();
      setText(this.problem, '');
    }
  }

  /** `state.record`. */
  update(rec) {
    if (!rec) return;
    this.active = Boolean(rec.active);
    this.box.dataset.active = String(this.active);
    setText(this.label, this.active ? 'REC' : 'REC off');
    setText(this.file, rec.file ? basename(rec.file) : '');
    this.file.title = rec.file ?? '';
    setText(this.msgs, rec.file ? `${rec.messages} msgs` : '');
    setText(this.drops, rec.file ? `${rec.dropped} dropped` : '');
    setClass(this.drops, 'rec-warn', rec.dropped > 0);
    setText(this.button, this.active ? 'Stop rec' : 'Record');
    this.button.setAttribute('aria-pressed', String(this.active));
  }

  /** An `error` frame: shown here when it answers a recent `record` request. */
  error(e) {
    if (performance.now() - this.askedAt > ANSWER_MS) return;
    setText(this.problem, `${e.code}: ${e.message}`);
  }

  /** An `event` frame: a recording that failed to start is said here. */
  event(e) {
    if (e.kind !== 'recording') return;
    setText(this.problem, e.level === 'error' ? e.message : '');
  }
}
