// keyboard.js — the keyboard as an input source (layout in layout.js): held keys give the six
// axes (−1, 0, +1 each) and the hold actions (Space = deadman), key presses fire actions.
// Keys typed into form fields are ignored, except Esc: for the operator the e-stop, from
// anywhere and always (it also closes every window); for an observer it only closes windows.
// All keys count as released when the window loses focus (no keyup arrives then).

import { AXES, KEYBOARD } from './layout.js';

function isTyping(target) {
  if (!(target instanceof Element)) return false;
  const tag = target.tagName;
  if (tag === 'TEXTAREA' || tag === 'SELECT') return true;
  if (tag === 'INPUT') return !['checkbox', 'radio', 'range', 'button'].includes(target.type);
  return target.isContentEditable;
}

const codeToAction = new Map();
for (const [action, codes] of Object.entries(KEYBOARD.buttons)) for (const c of codes) codeToAction.set(c, action);
const axisCodes = new Set(Object.values(KEYBOARD.axes).flatMap((b) => [...b.pos, ...b.neg]));

export class KeyboardInput {
  /**
   * @param {object} o
   * @param {(action:string)=>void} o.onAction press-edge actions (incl. 'group:N', 'view' and KEYBOARD.keys')
   */
  constructor({ onAction }) {
    this.onAction = onAction;
    this.down = new Set();
    this.enabled = true;
    this.keydown = (e) => this.onKey(e, true);
    this.keyup = (e) => this.onKey(e, false);
    this.clear = () => this.down.clear();
    window.addEventListener('keydown', this.keydown, true);
    window.addEventListener('keyup', this.keyup, true);
    window.addEventListener('blur', this.clear);
  }

  destroy() {
    window.removeEventListener('keydown', this.keydown, true);
    window.removeEventListener('keyup', this.keyup, true);
    window.removeEventListener('blur', this.clear);
    this.down.clear();
  }

  onKey(e, isDown) {
    const code = e.code;
    if (!isDown) { this.down.delete(code); return; }
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    const action = codeToAction.get(code);
    if (isTyping(e.target) && action !== 'estop') return;
    let handled = false;
    if (axisCodes.has(code) || action) {
      this.down.add(code);
      handled = true;
      if (action && !e.repeat) this.onAction(action);
    } else if (/^Digit[1-6]$/.test(code)) {
      if (!e.repeat) this.onAction(`group:${code.slice(5)}`);
      handled = true;
    } else if (code === 'KeyV') {
      if (!e.repeat) this.onAction('view');
      handled = true;
    } else if (KEYBOARD.keys[code]) {
      if (!e.repeat) this.onAction(KEYBOARD.keys[code]);
      handled = true;
    }
    // Space would click the focused button and arrows would scroll: the layout owns these keys.
    if (handled) e.preventDefault();
  }

  /** Current axes and held actions. */
  read() {
    const has = (codes) => codes.some((c) => this.down.has(c));
    const axes = AXES.map((a) => {
      const b = KEYBOARD.axes[a];
      return (has(b.pos) ? 1 : 0) - (has(b.neg) ? 1 : 0);
    });
    const held = {};
    for (const [action, codes] of Object.entries(KEYBOARD.buttons)) held[action] = has(codes);
    return { axes, held };
  }
}
