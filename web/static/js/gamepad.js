// gamepad.js — reads a browser gamepad (Gamepad API, standard mapping) through the current
// mapping: the six command axes with the deadzone applied, and which actions' buttons are held.
// Also captures "the next control the user moves" for remapping, and names bindings for display.

import { AXES, PAD_AXES, PAD_BUTTONS } from './layout.js';

/** The gamepad to use: the first connected pad with the standard mapping, else the first one. */
export function activePad() {
  let pads = [];
  try { pads = Array.from(navigator.getGamepads?.() ?? []); } catch { pads = []; }
  pads = pads.filter((p) => p && p.connected);
  return pads.find((p) => p.mapping === 'standard') ?? pads[0] ?? null;
}

function buttonValue(pad, i) {
  const b = pad.buttons?.[i];
  if (!b) return 0;
  if (typeof b === 'number') return b;
  return Number.isFinite(b.value) && b.value > 0 ? b.value : (b.pressed ? 1 : 0);
}

function buttonPressed(pad, i) {
  const b = pad.buttons?.[i];
  if (!b) return false;
  if (typeof b === 'number') return b > 0.5;
  return Boolean(b.pressed) || (Number.isFinite(b.value) && b.value > 0.5);
}

/**
 * Reads one binding's value in [-1, 1] with the deadzone, as the server's gilrs pad does: a
 * radial deadzone over the stick the axis belongs to (axes 0/1 and 2/3 pair up), rescaled to
 * start at 0 at its edge; a trigger or button counts only above the deadzone.
 */
function bindingValue(pad, b, dz) {
  if (Number.isInteger(b.axis)) {
    const v = pad.axes?.[b.axis] ?? 0;
    const w = pad.axes?.[b.axis ^ 1] ?? 0;
    const r = Math.hypot(v, w);
    if (!Number.isFinite(r) || r <= dz) return 0;
    const k = Math.min(1, (r - dz) / (1 - dz)) / r;
    return (b.invert ? -v : v) * k;
  }
  const trig = (x) => (x > dz ? Math.min(1, x) : 0);
  return trig(buttonValue(pad, b.pos)) - trig(buttonValue(pad, b.neg));
}

/**
 * @returns {{axes:number[], held:Object<string,boolean>}} axes after the deadzone; held: action → pressed
 */
export function readPad(pad, mapping, dz) {
  const axes = AXES.map((a) => Math.max(-1, Math.min(1, bindingValue(pad, mapping.axes[a], dz))));
  const held = {};
  for (const [action, index] of Object.entries(mapping.buttons)) held[action] = buttonPressed(pad, index);
  return { axes, held };
}

/** Human name of a binding. */
export function bindingName(b) {
  if (b === undefined || b === null) return '—';
  if (Number.isInteger(b)) return PAD_BUTTONS[b] ?? `button ${b}`;
  if (Number.isInteger(b.axis)) {
    const name = PAD_AXES[b.axis] ?? `axis ${b.axis}`;
    return b.invert ? `${name} (inverted)` : name;
  }
  return `${PAD_BUTTONS[b.pos] ?? `button ${b.pos}`} − ${PAD_BUTTONS[b.neg] ?? `button ${b.neg}`}`;
}

/**
 * Waits for the next control the user operates on the active pad: a button press, or a stick
 * axis pushed past half way. Resolves `{button}` or `{axis, negative}`; rejects on timeout/cancel.
 */
let capturing = 0;

/** True while a remap capture runs: button presses then bind, they do not act. */
export function isCapturing() { return capturing > 0; }

export function captureControl({ timeoutMs = 10000, allowAxis = true } = {}) {
  let raf = 0;
  let timer = 0;
  let cancel;
  capturing += 1;
  const promise = new Promise((resolve, reject) => {
    let baseline = null;
    cancel = () => { cancelAnimationFrame(raf); clearTimeout(timer); reject(new Error('cancelled')); };
    timer = setTimeout(() => { cancelAnimationFrame(raf); reject(new Error('no control was moved')); }, timeoutMs);
    const poll = () => {
      const pad = activePad();
      if (pad) {
        if (!baseline) {
          baseline = { axes: [...pad.axes], buttons: pad.buttons.map((_, i) => buttonPressed(pad, i)) };
        } else {
          for (let i = 0; i < pad.buttons.length; i += 1) {
            if (buttonPressed(pad, i) && !baseline.buttons[i]) {
              clearTimeout(timer);
              resolve({ button: i });
              return;
            }
          }
          if (allowAxis) {
            for (let i = 0; i < pad.axes.length; i += 1) {
              const d = pad.axes[i] - (baseline.axes[i] ?? 0);
              if (Math.abs(d) > 0.5) {
                clearTimeout(timer);
                resolve({ axis: i, negative: d < 0 });
                return;
              }
            }
          }
        }
      }
      raf = requestAnimationFrame(poll);
    };
    poll();
  });
  // Presses stay inert a moment after the capture, so the bound press does not also act.
  promise.finally(() => setTimeout(() => { capturing -= 1; }, 300)).catch(() => {});
  return { promise, cancel };
}
