// layout.js — the input layouts in one place: command axes, the button actions, the default
// gamepad mapping (W3C "standard" mapping, the same layout the server's gilrs pad uses), the
// keyboard layout and the on-screen layout. The input modules read their bindings from here and
// the help overlay prints these tables, so the documentation cannot drift from the behaviour.

/** Command axes, in the order of the protocol's `axes` array. */
export const AXES = ['x', 'y', 'z', 'roll', 'pitch', 'yaw'];

/** What each axis means (positive direction first). */
export const AXIS_LABELS = {
  x: 'x: forward + / back −',
  y: 'y: left + / right −',
  z: 'z: up + / down −',
  roll: 'roll: + / −',
  pitch: 'pitch: up + / down −',
  yaw: 'yaw: left + / right −',
};

/** Button actions. `hold` actions act while held, `press` actions on the press edge. */
export const ACTIONS = {
  deadman: { kind: 'hold', label: 'Deadman — hold to enable motion' },
  precision: { kind: 'hold', label: 'Precision ×0.25 (hold)' },
  cycle_target: { kind: 'press', label: 'Cycle target in the group' },
  cycle_group: { kind: 'press', label: 'Cycle mode group' },
  estop: { kind: 'press', label: 'E-STOP (latches)' },
  reset: { kind: 'press', label: 'Reset the e-stop' },
  toggle_axes: { kind: 'press', label: 'Object rotation axes: local ↔ world' },
  help: { kind: 'press', label: 'Help overlay' },
  speed_up: { kind: 'press', label: 'Speed scale +10 %' },
  speed_down: { kind: 'press', label: 'Speed scale −10 %' },
  gripper: { kind: 'press', label: 'Grippers of the targeted arms: close (open when all are closed)' },
};

/** Names of the standard mapping's buttons and axes, for display. */
export const PAD_BUTTONS = ['A', 'B', 'X', 'Y', 'LB', 'RB', 'LT', 'RT', 'Back', 'Start',
  'L3 (left stick press)', 'R3 (right stick press)', 'D-pad ▲', 'D-pad ▼', 'D-pad ◀', 'D-pad ▶', 'Guide'];
export const PAD_AXES = ['left stick ◀▶', 'left stick ▲▼', 'right stick ◀▶', 'right stick ▲▼'];

/**
 * Default gamepad mapping. An axis binding is either a stick axis `{axis, invert}` (value =
 * ±pad.axes[axis]) or a pair of buttons `{pos, neg}` (value = buttons[pos].value −
 * buttons[neg].value). Standard mapping: stick up and left are negative, hence `invert`.
 */
export const DEFAULT_PAD = {
  axes: {
    x: { axis: 1, invert: true },      // left stick up → forward
    y: { axis: 0, invert: true },      // left stick left → +y
    z: { pos: 7, neg: 6 },             // RT − LT
    roll: { pos: 15, neg: 14 },        // D-pad right / left
    pitch: { axis: 3, invert: true },  // right stick up → +pitch
    yaw: { axis: 2, invert: true },    // right stick left → +yaw
  },
  buttons: {
    deadman: 4,       // LB (hold)
    precision: 5,     // RB (hold)
    cycle_target: 0,  // A
    cycle_group: 3,   // Y
    estop: 1,         // B
    reset: 9,         // Start
    toggle_axes: 2,   // X
    help: 8,          // Back
    speed_up: 12,     // D-pad up
    speed_down: 13,   // D-pad down
    gripper: 11,      // R3 (right stick press), as on the server's gamepad
  },
};

/** Keyboard layout, by physical key (`KeyboardEvent.code`, named as on a US QWERTY board). */
export const KEYBOARD = {
  axes: {
    x: { pos: ['KeyW'], neg: ['KeyS'] },
    y: { pos: ['KeyA'], neg: ['KeyD'] },
    z: { pos: ['KeyR'], neg: ['KeyF'] },
    roll: { pos: ['KeyE'], neg: ['KeyQ'] },
    pitch: { pos: ['ArrowUp'], neg: ['ArrowDown'] },
    yaw: { pos: ['ArrowLeft'], neg: ['ArrowRight'] },
  },
  buttons: {
    deadman: ['Space'],
    precision: ['ShiftLeft', 'ShiftRight'],
    cycle_target: ['KeyT'],
    cycle_group: ['KeyG'],
    estop: ['Escape'],
    reset: ['Enter', 'NumpadEnter'],
    toggle_axes: ['KeyX'],
    help: ['KeyH', 'Slash'],
    speed_up: ['Equal', 'NumpadAdd'],
    speed_down: ['Minus', 'NumpadSubtract'],
    gripper: ['KeyC'],
  },
  /** Keys outside the gamepad's action set that press an action (`keyboard.js`). */
  keys: { KeyP: 'panel', KeyL: 'events', KeyM: 'record' },
  /** Keys outside the gamepad's action set. */
  extra: [
    ['1 … 6', 'select that mode group (its default target)'],
    ['V', '3D orbit view ↔ top-down view'],
    ['P', 'open / close the plot and event panel'],
    ['L', 'the event log (opens the panel on its Events tab)'],
    ['M', 'operator: start / stop recording the session (MCAP)'],
    ['Esc', 'operator: always the E-STOP (and it closes every window); observer: closes windows'],
  ],
};

/** Display names of key codes. */
export function keyName(code) {
  const named = {
    Space: 'Space', ShiftLeft: 'Shift', ShiftRight: 'Shift (right)', Escape: 'Esc', Enter: 'Enter',
    NumpadEnter: 'Keypad Enter', ArrowUp: '↑', ArrowDown: '↓', ArrowLeft: '←', ArrowRight: '→',
    Slash: '?', Equal: '+ / =', Minus: '−', NumpadAdd: 'Keypad +', NumpadSubtract: 'Keypad −',
  };
  if (named[code]) return named[code];
  if (code.startsWith('Key')) return code.slice(3);
  if (code.startsWith('Digit')) return code.slice(5);
  return code;
}

/** The on-screen deck, for the help overlay (the deck itself is built in onscreen.js). */
export const ONSCREEN = [
  ['Left stick (drag)', 'x / y — up = forward (+x), left = +y'],
  ['Right stick (drag)', 'yaw / pitch — left = +yaw, up = +pitch'],
  ['Z ▲ / Z ▼ (hold)', 'z up / down'],
  ['Roll ◀ / Roll ▶ (hold)', 'roll − / +'],
  ['HOLD TO ENABLE', 'deadman: motion only while held (touch: hold it with one finger, drag a stick with another; mouse: hold Space and drag)'],
  ['Precision', 'toggle ×0.25'],
  ['Group ⟳ / Target ⟳', 'cycle the mode group / the target'],
  ['Grip / Release UNIT', 'close / open that targeted arm\'s gripper (a cooperative group needs every grasping gripper closed; a holding one opens only in group 1)'],
  ['E-STOP / Reset', 'latch / clear the emergency stop'],
  ['Speed', 'speed scale 10–100 %'],
];

/** Speed scale and precision. */
export const SPEED = { min: 0.1, max: 1.0, step: 0.1, default: 1.0, precision: 0.25 };
/** Default stick deadzone (the server's gilrs pad uses the same default). */
export const DEFAULT_DEADZONE = 0.1;
