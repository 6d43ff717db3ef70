// main.js — the console's entry point: reads the token from the URL, starts the link (the
// WebSocket runs in a worker, link.worker.js) and wires it to the 3D view, the mode banner,
// the status panel, the unit list and direct selection, the safety banners, and — only while
// this page operates — the input devices, the on-screen deck and the settings. Observers get
// the same live view with every control absent.

import { Link } from './link.js';
import { Settings } from './settings.js';
import { View } from './view.js';
import { World } from './world.js';
import { ModeBanner } from './mode.js';
import { StatusPanel } from './status.js';
import { Selection, PendingBar, UnitList } from './units.js';
import { Help } from './help.js';
import { SettingsPanel } from './settings-panel.js';
import { KeyboardInput } from './keyboard.js';
import { InputController } from './input.js';
import { Deck } from './onscreen.js';
import { el, setText, toast } from './ui.js';
import { rule, setHello } from './rules.js';

const $ = (id) => document.getElementById(id);
const TOKEN_KEY = 'coop-teleop.token';

// --- token: from the URL once, then kept for this tab only and removed from the address bar
const params = new URLSearchParams(location.search);
let token = params.get('token');
if (token) sessionStorage.setItem(TOKEN_KEY, token);
else token = sessionStorage.getItem(TOKEN_KEY);
const forceObserver = params.get('role') === 'observer';
const takeover = ['1', 'true', 'yes'].includes(params.get('takeover') ?? '');
if (params.has('token') || params.has('takeover')) {
  params.delete('token');
  params.delete('takeover');
  const q = params.toString();
  history.replaceState(null, '', `${location.pathname}${q ? `?${q}` : ''}${location.hash}`);
}

const settings = new Settings();
const conn = new Link({ token: forceObserver ? null : token, takeover });
const send = (msg) => {
  if (uiRole !== 'operator') return false;
  const ok = conn.send(msg);
  if (!ok) toast('Not connected: nothing was sent', 'warn');
  return ok;
};

let hello = null;
let state = null;
let stateAt = 0;
let uiRole = null;
let systemKey = '';
let parts = new Map();
let deck = null;
let settingsPanel = null;
let busyHint = false;

const view = new View($('view'), { onPick: (hit) => { if (hit) selection.pick(hit.unit, hit.part); } });
const world = new World(view);
const banner = new ModeBanner($('mode-banner'), (group) => send({ type: 'select', group, targets: [] }));
const status = new StatusPanel({ top: $('status-top'), bottom: $('status-bottom') });
const selection = new Selection(send);
const units = new UnitList($('units'), (unit, part) => selection.pick(unit, part));
let pendingBar = null;
const help = new Help($('help'), settings);
const keyboard = new KeyboardInput({ onAction: (a) => act(a) });
const input = new InputController({ conn, settings, keyboard, onAction: (a) => act(a) });

view.setMode(settings.view);

// --- actions (gamepad, keyboard, deck)
function act(action) {
  if (action === 'help') { help.toggle(); return; }
  if (action === 'view') { setView(view.mode === 'top' ? 'orbit' : 'top'); return; }
  if (uiRole !== 'operator') return;
  switch (action) {
    case 'cycle_group': case 'cycle_target': case 'estop': case 'reset':
      send({ type: action });
      break;
    case 'toggle_axes': {
      const next = state?.options?.rotation_axes === 'world' ? 'local' : 'world';
      if (send({ type: 'options', rotation_axes: next })) toast(`Object rotation axes: ${next === 'local' ? 'object (local)' : 'world'}`, 'info', 2000);
      break;
    }
    case 'speed_up': case 'speed_down':
      settings.stepSpeed(action === 'speed_up' ? 1 : -1);
      toast(`Speed scale ${Math.round(settings.speed * 100)} %`, 'info', 1500);
      break;
    default:
      if (action.startsWith('group:')) send({ type: 'select', group: Number(action.slice(6)), targets: [] });
  }
}

function setView(mode) {
  view.setMode(mode);
  settings.set('view', view.mode);
  for (const b of document.querySelectorAll('[data-view]')) b.classList.toggle('on', b.dataset.view === view.mode);
}

// --- view toolbar (a view control, not a robot control: observers have it too)
function buildToolbar() {
  const bar = $('view-tools');
  const viewBtn = (mode, label) => el('button', { type: 'button', class: `btn btn-seg${view.mode === mode ? ' on' : ''}`, dataset: { view: mode }, on: { click: () => setView(mode) } }, label);
  const reach = el('button', {
    type: 'button', class: `btn btn-seg${settings.showReach ? ' on' : ''}`, id: 'btn-reach', title: 'Reach shells of the arms this mode involves',
    on: { click: () => { settings.set('showReach', !settings.showReach); reach.classList.toggle('on', settings.showReach); redraw(); } },
  }, 'Reach');
  const labels = el('button', {
    type: 'button', class: `btn btn-seg${settings.showLabels ? ' on' : ''}`, id: 'btn-labels',
    on: { click: () => { settings.set('showLabels', !settings.showLabels); labels.classList.toggle('on', settings.showLabels); redraw(); } },
  }, 'Labels');
  bar.replaceChildren(viewBtn('orbit', '3D'), viewBtn('top', 'Top'),
    el('button', { type: 'button', class: 'btn btn-seg', id: 'btn-fit', on: { click: () => world.fitAll() } }, 'Fit'), reach, labels);
}
buildToolbar();

function redraw() {
  if (state) world.update(state, { pending: selection.group === state.mode.group ? selection.pending : [], showReach: settings.showReach, showLabels: settings.showLabels });
}

// --- header actions depend on the role
function buildHeader() {
  const box = $('header-actions');
  const items = [el('button', { type: 'button', class: 'btn', id: 'btn-help', on: { click: () => help.toggle() } }, 'Help')];
  if (uiRole === 'operator') {
    items.push(el('button', { type: 'button', class: 'btn', id: 'btn-settings', 'data-control': 'settings', on: { click: () => settingsPanel?.toggle() } }, 'Settings'));
    items.push(el('button', { type: 'button', class: 'btn', id: 'btn-release', 'data-control': 'release', title: 'Stop operating (become an observer)', on: { click: () => { conn.release(); sessionStorage.removeItem(TOKEN_KEY); } } }, 'Release'));
  } else if (uiRole === 'observer') {
    items.push(el('button', { type: 'button', class: 'btn btn-primary', id: 'btn-operate', title: 'Ask for the operator role with the token', on: { click: () => showClaim() } }, 'Operate…'));
  }
  box.replaceChildren(...items);
  const badge = $('role-badge');
  setText(badge, uiRole ? uiRole.toUpperCase() : '…');
  badge.dataset.role = uiRole ?? '';
}

// --- claim form (observers ask to operate)
function showClaim(prefillTakeover = false) {
  const box = $('claim');
  const tokenInput = el('input', { type: 'password', id: 'claim-token', autocomplete: 'current-password', placeholder: 'operator token', value: conn.token ?? '' });
  const take = el('input', { type: 'checkbox', id: 'claim-takeover', checked: prefillTakeover });
  const msg = el('div', { class: 'claim-msg', id: 'claim-msg' });
  const form = el('form', {
    class: 'help-card claim-card', id: 'claim-form',
    on: {
      submit: (e) => {
        e.preventDefault();
        setText(msg, '');
        if (!tokenInput.value) { setText(msg, 'Enter the operator token.'); return; }
        if (!conn.claim(tokenInput.value, take.checked)) setText(msg, 'Not connected.');
      },
    },
  },
  el('div', { class: 'help-head' }, el('h2', { text: 'Operate' }), el('button', { type: 'button', class: 'btn', on: { click: () => { box.hidden = true; } } }, 'Cancel')),
  el('p', { text: 'The operator token is printed by the server at start-up. Only one person operates; everyone else watches.' }),
  el('label', { class: 'set-row' }, el('span', { text: 'Token' }), tokenInput),
  el('label', { class: 'set-row' }, el('span', { text: 'Take over from the current operator' }), take),
  msg,
  el('div', { class: 'claim-actions' }, el('button', { type: 'submit', class: 'btn btn-primary', id: 'claim-submit' }, 'Operate')));
  box.replaceChildren(form);
  box.hidden = false;
  tokenInput.focus();
}

// --- role: the operator gets the controls; observers get none of them
function applyRole(role) {
  if (role === uiRole) return;
  uiRole = role;
  document.body.dataset.role = role;
  const op = role === 'operator';
  input.setEnabled(op);
  view.pickEnabled = op;
  selection.clear();
  if (op) {
    deck = new Deck($('deck'), { onAction: act, settings });
    input.setDeck(deck);
    settingsPanel = new SettingsPanel($('settings'), { settings, send });
    pendingBar = new PendingBar($('pending'), selection);
    $('deck').hidden = false;
    $('claim').hidden = true;
  } else {
    deck?.destroy();
    deck = null;
    input.setDeck(null);
    settingsPanel?.destroy();
    settingsPanel = null;
    pendingBar = null;
    $('deck').replaceChildren();
    $('deck').hidden = true;
    $('pending').replaceChildren();
    $('pending').hidden = true;
  }
  buildHeader();
  if (hello) {
    banner.setGroups(hello.groups, op);
    units.setSystem(hello.system, op);
  }
  if (state) onState(state);
}

function setSystem(h) {
  hello = h;
  setHello(h);
  input.start(rule('server.command_rate_hz'));
  setText($('system-name'), h.system.name);
  document.title = `coop-teleop · ${h.system.name}`;
  parts = new Map();
  for (const u of h.system.units) {
    if (u.arm) parts.set(u.arm.id, { kind: 'arm', cfg: u.arm });
    if (u.base) parts.set(u.base.id, { kind: 'base', cfg: u.base });
  }
  const key = JSON.stringify(h.system);
  if (key !== systemKey) {
    systemKey = key;
    world.setSystem(h.system);
    selection.setSystem(h.system);
  }
  banner.setGroups(h.groups, uiRole === 'operator');
  units.setSystem(h.system, uiRole === 'operator');
}

// --- alerts: the safety state, impossible to miss. One strip, most severe first; when all is
// well it says so (and, for the operator, whether motion is enabled).
function alerts() {
  const out = [];
  const open = conn.status === 'open';
  const op = uiRole === 'operator';
  if (!open) {
    const wait = Math.max(0, (conn.retryAt - performance.now()) / 1000);
    out.push(['conn', conn.status === 'connecting' ? 'Connecting to the console…' : `CONNECTION LOST — reconnecting in ${wait.toFixed(1)} s (attempt ${conn.attempt}); the view shows the last state received`, 'retry']);
  }
  const s = state;
  if (s) {
    const sf = s.safety;
    if (sf.estop) out.push(['estop', op ? 'E-STOP LATCHED — all motion stopped · Start / Enter / Reset clears it' : 'E-STOP LATCHED — all motion stopped · the operator must reset it']);
    for (const f of sf.freeze ?? []) out.push(['freeze', `FROZEN — ${f.message}`]);
    if (open && performance.now() - stateAt > 1000) out.push(['warn', `No state from the server for ${((performance.now() - stateAt) / 1000).toFixed(1)} s`]);
    if (op && input.paused && input.paused !== 'new operator session') out.push(['warn', `Input paused (${input.paused}) — release the deadman, then press it again`]);
    else if (s.operator?.connected && sf.rearm && !sf.estop) out.push(['warn', op ? 'Release and press the deadman to enable (LB · Space · HOLD TO ENABLE)' : 'Waiting for the operator to release and press the deadman']);
    if (sf.recentre && !sf.estop) out.push(['warn', op ? 'Mode changed — centre the sticks to move in the new mode' : 'Mode changed — waiting for the operator to centre the sticks']);
    if (s.operator?.connected && sf.watchdog && !sf.rearm && !sf.estop && s.operator.source === 'browser' && s.operator.command_seq !== null) out.push(['warn', `WATCHDOG — operator commands are late (> ${rule('control.watchdog_s')} s) and count as zero`]);
    if (!s.operator?.connected) out.push(['info', 'No operator connected — bases stopped, arms holding']);
    if (s.operator?.source === 'server_gamepad') out.push(['info', 'Driven by the gamepad on the server machine']);
    if (!op && busyHint) out.push(['info', 'Someone else operates: you are observing', 'takeover']);
    if (out.length === 0) {
      if (sf.active) out.push(['ok', `ENABLED — ${s.motion?.active ? 'moving' : 'motion allowed'}`, null, 'enabled']);
      else out.push(['ok', op ? 'Ready — hold the deadman (LB · Space · HOLD TO ENABLE) to move' : 'Watching live — operator connected, deadman released']);
    }
  }
  return out;
}

function showAlerts() {
  const list = alerts();
  const key = list.map((a) => a.join(':')).join('|');
  document.body.classList.toggle('estop', Boolean(state?.safety.estop));
  document.body.classList.toggle('disconnected', conn.status !== 'open');
  if (key === showAlerts.key) return;
  showAlerts.key = key;
  $('alerts').replaceChildren(...list.map(([kind, text, extra, sub]) => el('div', { class: `alert alert-${kind}`, role: kind === 'estop' ? 'alert' : 'status', dataset: { kind: sub ?? kind } },
    el('span', { text, title: text }),
    extra === 'retry' ? el('button', { type: 'button', class: 'btn btn-small', on: { click: () => conn.retryNow() } }, 'Retry now') : null,
    extra === 'takeover' ? el('button', { type: 'button', class: 'btn btn-small', on: { click: () => showClaim(true) } }, 'Take over…') : null)));
}

function deadmanState() {
  const sf = state?.safety;
  const l = input.last;
  if (sf?.estop) return 'estop';
  if (l.deadmanInput && input.paused) return 'paused';
  if (l.deadmanInput && sf?.rearm) return 'rearm';
  if (l.deadman && sf?.deadman) return 'enabled';
  return 'idle';
}

function onState(s) {
  state = s;
  stateAt = performance.now();
  selection.follow(s.mode);
  banner.update(s.mode, s.options, parts);
  status.update(s, { mySession: conn.session, local: uiRole === 'operator' ? { deadmanInput: input.last.deadmanInput, paused: input.paused } : null });
  units.update(s, selection.group === s.mode.group ? selection.pending : []);
  pendingBar?.update(s.mode);
  settingsPanel?.setState(s);
  input.browserSource = s.operator?.source !== 'server_gamepad';
  if (s.mode.group !== onState.group || s.mode.targets.join() !== onState.targets) {
    if (onState.group !== undefined) {
      const b = $('mode-banner');
      b.classList.remove('flash');
      void b.offsetWidth;
      b.classList.add('flash');
    }
    onState.group = s.mode.group;
    onState.targets = s.mode.targets.join();
  }
  redraw();
  showAlerts();
}

// --- connection events
conn.addEventListener('hello', (e) => setSystem(e.detail));
conn.addEventListener('state', (e) => onState(e.detail));
conn.addEventListener('role', (e) => {
  const { role, reason, message } = e.detail;
  if (role === null) return; // disconnected: keep the role's UI until the reconnect says otherwise
  if (role === 'operator') busyHint = false;
  if (reason === 'taken_over') toast(message ?? 'Another operator took over: you are now an observer', 'warn', 8000);
  if (reason === 'claimed') toast('You are the operator', 'ok');
  if (reason === 'released') toast('You are now an observer', 'info');
  applyRole(role);
});
conn.addEventListener('error', (e) => {
  const { code, message } = e.detail;
  if (code === 'operator_busy') busyHint = true;
  const msg = $('claim-msg');
  if (msg && !$('claim').hidden && (code === 'unauthorized' || code === 'operator_busy')) setText(msg, message);
  if (code === 'unauthorized') sessionStorage.removeItem(TOKEN_KEY);
  const kind = ['read_only', 'unauthorized', 'operator_busy', 'rate_limited', 'stale'].includes(code) ? 'warn' : 'error';
  toast(`${code}: ${message}`, kind);
  showAlerts();
});
conn.addEventListener('status', () => { status.showConnection(conn, uiRole, view); showAlerts(); });

input.addEventListener('tick', () => {
  deck?.showDeadman(deadmanState());
});
input.addEventListener('paused', () => showAlerts());

setInterval(() => {
  status.showConnection(conn, uiRole, view);
  status.showInput(uiRole === 'operator' ? {
    source: state?.operator?.source ?? 'browser', pad: input.padId, standard: input.padMapping === 'standard',
    rate: input.rate(), rateWanted: rule('server.command_rate_hz'), stalls: conn.staleCount ?? 0, speed: settings.speed, precision: input.last.precision, axes: state?.options, sent: input.last,
  } : null);
  setText($('latency-pill'), conn.rtt.last === null || conn.status !== 'open' ? 'rtt —' : `rtt ${Math.round(conn.rtt.last)} ms`);
  setText($('observers-pill'), `${state?.clients?.observers ?? 0} watching`);
  const pill = $('conn-pill');
  pill.dataset.status = conn.status;
  setText(pill, conn.status === 'open' ? 'live' : conn.status === 'connecting' ? 'connecting' : 'reconnecting');
  showAlerts();
}, 250);

window.addEventListener('gamepadconnected', (e) => toast(`Gamepad connected: ${e.gamepad?.id ?? 'unknown'}${e.gamepad?.mapping === 'standard' ? '' : ' (not standard mapping: check Settings)'}`, 'info'));
window.addEventListener('gamepaddisconnected', (e) => toast(`Gamepad disconnected: ${e.gamepad?.id ?? ''} — input paused`, 'warn'));

// Handle for tests and for the curious (read-only use).
window.coopTeleop = {
  conn, settings, view, world, input, selection,
  get state() { return state; },
  get hello() { return hello; },
  get role() { return uiRole; },
  get errors() { return conn.errors; },
};

buildHeader();

