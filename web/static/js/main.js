// main.js — the console's entry point: reads the token from the URL, starts the link (the
// WebSocket runs in a worker, link.worker.js) and wires it to the 3D view, the mode banner,
// the status panel, the unit list and direct selection, the safety banners, and — only while
// this page operates — the input devices, the on-screen deck and the settings; and the drawer
// of plots and events with the recording's indicator (dock.js). Observers get the same live
// view with every control absent.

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
import { el, num, setText, toast } from './ui.js';
import { rule, setHello } from './rules.js';
import { strainLevel, strainText, verdict } from './verdict.js';
import { Feedback } from './feedback.js';
import { closeBases } from './proximity.js';
import { Dock } from './dock.js';
import { GripperButtons, GripperPanel, toggleMessages } from './grippers.js';
import { Timeline } from './timeline.js';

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
let gripperButtons = null;
const gripperPanel = new GripperPanel();
document.querySelector('.units-section')?.after(gripperPanel.el);
let settingsPanel = null;
let busyHint = false;
let proximity = [];
const veil = document.querySelector('.stale-veil');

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

const feedback = new Feedback(settings);
const dock = new Dock($('dock'), send);
// A replay (hello.replay) gets its timeline; a live console never shows it.
const timeline = new Timeline(conn);

view.setMode(settings.view);
// The camera the user moved is remembered per system; a resize re-frames one they did not move.
view.onCameraMoved = () => { if (hello) settings.saveCamera(hello.system.name, view.cameraState()); };
view.onResized = () => { if (!view.userMoved && world.fitted) world.fitAll(); };

// --- actions (gamepad, keyboard, deck)
function act(action) {
  if (action === 'help') { help.toggle(); return; }
  if (action === 'view') { setView(view.mode === 'top' ? 'orbit' : 'top'); return; }
  if (action === 'panel') { dock.toggle(); return; }
  if (action === 'events') { dock.select('events'); return; }
  if (action === 'estop') closeOverlays(); // so that the e-stop banner shows
  // An observer's Esc only closes windows: its stop is the on-screen E-STOP button.
  if (uiRole !== 'operator') return;
  switch (action) {
    case 'cycle_group': case 'cycle_target': case 'estop': case 'reset':
      send({ type: action });
      break;
    case 'record':
      dock.record.toggle();
      break;
    case 'toggle_axes': {
      const next = state?.options?.rotation_axes === 'world' ? 'local' : 'world';
      if (send({ type: 'options', rotation_axes: next })) toast(`Object rotation axes: ${next === 'local' ? 'object (local)' : 'world'}`, 'info', 2000);
      break;
    }
    case 'gripper': {
      const messages = toggleMessages(state, hello?.system);
      if (messages.length === 0) toast('No gripper on the targeted parts', 'info', 2000);
      for (const m of messages) send(m);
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

/** Closes help, settings and the claim form (an e-stop does, so its banner is seen). */
function closeOverlays() {
  help.hide();
  settingsPanel?.hide();
  $('claim').hidden = true;
  $('confirm').hidden = true;
}

/** An observer's stop (with `[server] observer_estop`): straight to the link, never gated. */
function observerStop() {
  closeOverlays();
  if (!conn.send({ type: 'estop' })) toast('Not connected: the stop was not sent', 'error');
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
  const fit = () => {
    if (hello) settings.forgetCamera(hello.system.name);
    view.userMoved = false;
    world.fitAll();
  };
  const follow = el('button', {
    type: 'button', class: `btn btn-seg${settings.follow ? ' on' : ''}`, id: 'btn-follow', title: 'Keep the targeted units in the middle of the view',
    on: { click: () => { settings.set('follow', !settings.follow); follow.classList.toggle('on', settings.follow); redraw(); } },
  }, 'Follow');
  bar.replaceChildren(viewBtn('orbit', '3D'), viewBtn('top', 'Top'),
    el('button', { type: 'button', class: 'btn btn-seg', id: 'btn-fit', title: 'Frame every robot', on: { click: fit } }, 'Fit'), follow, reach, labels);
}
buildToolbar();

function redraw() {
  if (!state) return;
  proximity = closeBases(hello?.system, state, settings.clearance);
  const centre = world.update(state, {
    pending: selection.group === state.mode.group ? selection.pending : [],
    showReach: settings.showReach, showLabels: settings.showLabels, close: proximity,
  });
  if (settings.follow && centre && world.fitted) view.centreOn(centre);
}

// --- header actions depend on the role
function buildHeader() {
  help.role = uiRole;
  help.observerStop = Boolean(hello?.server?.observer_estop);
  const box = $('header-actions');
  const items = [el('button', { type: 'button', class: 'btn', id: 'btn-help', on: { click: () => help.toggle() } }, 'Help')];
  if (uiRole === 'operator') {
    items.push(el('button', { type: 'button', class: 'btn', id: 'btn-settings', 'data-control': 'settings', on: { click: () => settingsPanel?.toggle() } }, 'Settings'));
    items.push(el('button', { type: 'button', class: 'btn', id: 'btn-release', 'data-control': 'release', title: 'Stop operating (become an observer)', on: { click: () => { conn.release(); sessionStorage.removeItem(TOKEN_KEY); } } }, 'Release'));
  } else if (uiRole === 'observer' && !hello?.replay) {
    items.push(el('button', { type: 'button', class: 'btn btn-primary', id: 'btn-operate', title: 'Ask for the operator role with the token', on: { click: () => showClaim() } }, 'Operate…'));
    if (hello?.server?.observer_estop) {
      items.unshift(el('button', {
        type: 'button', class: 'btn-estop btn-estop-observer', id: 'btn-observer-estop', title: 'Emergency stop: latches for everyone; only the operator can reset it',
        on: { pointerdown: (e) => { e.preventDefault(); observerStop(); }, keydown: (e) => { if (e.key === 'Enter' || e.key === ' ') observerStop(); } },
      }, 'E-STOP'));
    }
  }
  box.replaceChildren(...items);
  const badge = $('role-badge');
  setText(badge, hello?.replay ? 'REPLAY' : uiRole ? uiRole.toUpperCase() : '…');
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
  feedback.setEnabled(op);
  view.pickEnabled = op;
  dock.record.setOperator(op);
  selection.clear();
  if (op) {
    deck = new Deck($('deck'), { onAction: act, settings });
    input.setDeck(deck);
    gripperButtons = new GripperButtons(send);
    // Over the 3D view's top-left corner, not in the deck: a row more in the deck would cost
    // the tablet layout its half-height view.
    $('view').append(gripperButtons.el);
    settingsPanel = new SettingsPanel($('settings'), { settings, send });
    pendingBar = new PendingBar($('pending'), selection);
    $('deck').hidden = false;
    $('claim').hidden = true;
  } else {
    deck?.destroy();
    deck = null;
    gripperButtons?.el.remove();
    gripperButtons = null;
    input.setDeck(null);
    settingsPanel?.destroy();
    settingsPanel = null;
    pendingBar = null;
    $('deck').replaceChildren();
    $('deck').hidden = true;
    $('pending').replaceChildren();
    $('pending').hidden = true;
    $('confirm').hidden = true; // an operator's question (re-anchor) is no observer's to answer
  }
  buildHeader();
  if (hello) {
    banner.setGroups(hello.groups, op);
    units.setSystem(hello.system, op);
  }
  status.setAnchor(hello?.system, op ? anchorOdometry : null);
  showOdometry();
  if (state) onState(state);
}

/** The bases localised by odometry (hello: `localised_by`), whose poses drift. */
function odometryBases() {
  return (hello?.system?.units ?? []).filter((u) => u.base?.localised_by === 'odometry').map((u) => `${u.id}.base`);
}

/** The top bar's ODOMETRY badge: on every page and at every size while some base drifts. */
function showOdometry() {
  const bases = odometryBases();
  const badge = $('loc-badge');
  badge.hidden = bases.length === 0;
  badge.title = `Localised by odometry, which drifts: ${bases.join(', ')}${uiRole === 'operator' ? ' (click to re-anchor them at their start poses)' : ''}`;
}

$('loc-badge').addEventListener('click', () => {
  if (uiRole === 'operator') anchorOdometry();
  else toast($('loc-badge').title, 'info');
});

/**
 * Re-anchoring makes every odometry base's pose jump to its start pose: it asks first, naming
 * the bases (from the status panel's button and from the badge, so also on a phone).
 */
function anchorOdometry() {
  const bases = odometryBases();
  const box = $('confirm');
  const cancel = el('button', { type: 'button', class: 'btn', id: 'anchor-cancel', on: { click: () => { box.hidden = true; } } }, 'Cancel');
  const go = el('button', {
    type: 'button', class: 'btn btn-primary', id: 'anchor-confirm',
    on: { click: () => { box.hidden = true; send({ type: 'anchor_odometry' }); } },
  }, 'Re-anchor');
  box.replaceChildren(el('div', { class: 'help-card claim-card', id: 'anchor-card', role: 'dialog', 'aria-modal': 'true', 'aria-labelledby': 'anchor-title' },
    el('div', { class: 'help-head' }, el('h2', { id: 'anchor-title', text: 'Re-anchor odometry' })),
    el('p', { text: `${bases.join(', ')} will be taken as standing at their start poses of the config (odom_start), now. Drive them onto their marks first. The console refuses while anything moves or the deadman is held.` }),
    el('div', { class: 'claim-actions' }, cancel, go)));
  box.hidden = false;
  cancel.focus();
}

function setSystem(h) {
  hello = h;
  setHello(h);
  status.setAnchor(h.system, uiRole === 'operator' ? anchorOdometry : null);
  showOdometry();
  input.start(rule('server.command_rate_hz'));
  setText($('system-name'), h.system.name);
  gripperPanel.setSystem(h.system);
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
  world.savedCamera = settings.camera(h.system.name);
  dock.plots.setSystem(h.system);
  dock.events.reset();
  buildHeader();
}

// --- alerts: the safety state, impossible to miss. One strip, most severe first, in the words
// and colours of verdict.js (the deadman button and the stale veil use the same verdict); when
// all is well it says so. With the link down it claims nothing the last state cannot vouch for.
function currentVerdict() {
  return verdict({ state, open: conn.status === 'open', age: (performance.now() - stateAt) / 1000, operator: uiRole === 'operator' });
}

/** "E-STOP LATCHED by an observer (session 7)…", from `safety.estop_by`. */
function estopText(s, op) {
  const by = s.safety.estop_by;
  const who = !by ? '' : by.session !== null && by.session === conn.session ? ' by you'
    : by.role === 'server_gamepad' ? ' by the server gamepad'
      : ` by ${by.role === 'observer' ? 'an observer' : 'the operator'}${by.session !== null ? ` (session ${by.session})` : ''}`;
  return `E-STOP LATCHED${who} — all motion stopped · ${op ? 'Start / Enter / Reset clears it' : 'only the operator can reset it'}`;
}

function alerts() {
  const out = [];
  const op = uiRole === 'operator';
  const s = state;
  const v = currentVerdict();
  if (conn.status !== 'open') {
    const wait = Math.max(0, (conn.retryAt - performance.now()) / 1000);
    if (conn.status === 'connecting' && !s) out.push(['conn', 'Connecting to the console…', null, 'disconnected']);
    else out.push(['conn', `CONNECTION LOST — reconnecting in ${wait.toFixed(1)} s (attempt ${conn.attempt}); the view shows the last state received, not the robots now`, 'retry', 'disconnected']);
    if (s?.safety.estop) out.push(['estop', 'E-STOP was latched when the link was lost']);
    return out;
  }
  if (!s) return out;
  const sf = s.safety;
  if (v.kind === 'stale') out.push(['warn', v.text, null, 'stale']);
  if (sf.estop) out.push(['estop', estopText(s, op), null, 'estop']);
  for (const f of sf.freeze ?? []) out.push(['freeze', `FROZEN — ${f.message}`, null, 'frozen']);
  if (v.kind === 'limited') out.push(['warn', v.text, null, 'limited']);
  const strain = strainLevel(s.object);
  if (!sf.estop && !(sf.freeze ?? []).length && (strain === 'warn' || strain === 'freeze')) {
    out.push(['warn', strainText(s.object), null, 'strain']);
  }
  for (const p of proximity) out.push(['warn', `TOO CLOSE — ${p.a} and ${p.b} are ${num(p.gap, 2)} m apart (clearance ${num(settings.clearance, 2)} m, Settings)`, null, 'proximity']);
  if (op && input.paused && input.paused !== 'new operator session') out.push(['warn', `Input paused (${input.paused}) — release the deadman, then press it again`]);
  else if (s.operator?.connected && sf.rearm && !sf.estop) out.push(['warn', op ? 'Release and press the deadman to enable (LB · Space · HOLD TO ENABLE)' : 'Waiting for the operator to release and press the deadman']);
  if (sf.recentre && !sf.estop) out.push(['warn', op ? 'Mode changed — centre the sticks to move in the new mode' : 'Mode changed — waiting for the operator to centre the sticks']);
  if (s.operator?.connected && sf.watchdog && !sf.rearm && !sf.estop && s.operator.source === 'browser' && s.operator.command_seq !== null) out.push(['warn', `WATCHDOG — operator commands are late (> ${rule('control.watchdog_s')} s) and count as zero`]);
  if (!s.operator?.connected && v.kind !== 'idle') out.push(['info', 'No operator connected — bases stopped, arms holding']);
  if (s.operator?.source === 'server_gamepad') out.push(['info', 'Driven by the gamepad on the server machine']);
  if (!op && busyHint) out.push(['info', 'Someone else operates: you are observing', 'takeover']);
  if (out.length === 0) out.push([v.level === 'ok' ? 'ok' : v.level === 'idle' ? 'idle' : v.level, v.text, null, v.kind]);
  return out;
}

function showAlerts() {
  const list = alerts();
  const v = currentVerdict();
  const key = list.map((a) => a.join(':')).join('|');
  document.body.classList.toggle('estop', Boolean(state?.safety.estop) && conn.status === 'open');
  document.body.classList.toggle('disconnected', conn.status !== 'open');
  document.body.classList.toggle('stale', v.kind === 'stale' || v.kind === 'disconnected');
  document.body.dataset.verdict = v.kind;
  const age = (performance.now() - stateAt) / 1000;
  setText(veil, state ? `NO LIVE DATA — last state ${num(age, 1)} s ago` : 'NO LIVE DATA');
  if (key === showAlerts.key) return;
  showAlerts.key = key;
  $('alerts').replaceChildren(...list.map(([kind, text, extra, sub]) => el('div', { class: `alert alert-${kind}`, role: kind === 'estop' ? 'alert' : 'status', dataset: { kind: sub ?? kind } },
    el('span', { text, title: text }),
    extra === 'retry' ? el('button', { type: 'button', class: 'btn btn-small', on: { click: () => conn.retryNow() } }, 'Retry now') : null,
    extra === 'takeover' ? el('button', { type: 'button', class: 'btn btn-small', on: { click: () => showClaim(true) } }, 'Take over…') : null)));
}

/** The deadman button's state, from the same verdict as the strip. */
function deadmanState() {
  const v = currentVerdict();
  if (v.kind === 'disconnected') return { name: 'offline' };
  if (v.kind === 'stale') return { name: 'stale' };
  const sf = state.safety;
  const l = input.last;
  if (sf.estop) return { name: 'estop' };
  if (l.deadmanInput && input.paused) return { name: 'paused' };
  if (l.deadmanInput && sf.rearm) return { name: 'rearm' };
  if (!(l.deadman && sf.deadman)) return { name: 'idle' };
  const scale = Number.isFinite(sf.step_scale) ? sf.step_scale : 1;
  const step = scale < 0.999 ? `${Math.round(scale * 100)} % of the step applied` : 'a limit acts — see the strip';
  if (v.kind === 'frozen') return { name: 'frozen', sub: 'motion frozen — see the strip' };
  if (v.kind === 'limited') return { name: 'limited', sub: step };
  if (v.kind === 'strain') return { name: 'strain', sub: 'grasp strained — ease off' };
  return { name: v.kind === 'moving' ? 'moving' : 'enabled' };
}

function onState(s) {
  if (s.safety.estop && !state?.safety.estop) closeOverlays(); // the banner must show
  feedback.state(s);
  state = s;
  stateAt = performance.now();
  selection.follow(s.mode);
  banner.update(s.mode, s.options, parts);
  status.update(s, { mySession: conn.session, local: uiRole === 'operator' ? { deadmanInput: input.last.deadmanInput, paused: input.paused } : null });
  units.update(s, selection.group === s.mode.group ? selection.pending : []);
  pendingBar?.update(s.mode);
  settingsPanel?.setState(s);
  dock.plots.push(s);
  dock.record.update(s.record);
  gripperPanel.update(s, hello?.system);
  gripperButtons?.update(s, hello?.system);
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
conn.addEventListener('event', (e) => {
  dock.events.add(e.detail);
  dock.record.event(e.detail);
  // The re-anchor moves every odometry base's pose in the view at once: say it happened.
  if (e.detail.kind === 'anchor') toast(`Odometry re-anchored: ${(e.detail.parts ?? []).join(', ')} at the start poses`, 'ok');
});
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
  dock.record.error(e.detail);
  const kind = ['read_only', 'unauthorized', 'operator_busy', 'rate_limited', 'stale'].includes(code) ? 'warn' : 'error';
  toast(`${code}: ${message}`, kind);
  showAlerts();
});
let linkWas = null;
conn.addEventListener('status', () => {
  if (conn.status !== 'open' && linkWas === 'open') feedback.linkLost();
  linkWas = conn.status;
  status.showConnection(conn, uiRole, view);
  showAlerts();
});

input.addEventListener('tick', () => {
  if (deck) deck.showDeadman(deadmanState());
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
  setText(pill, conn.status === 'open' ? (hello?.replay ? 'replay' : 'live') : conn.status === 'connecting' ? 'connecting' : 'reconnecting');
  showAlerts();
}, 250);

window.addEventListener('gamepadconnected', (e) => toast(`Gamepad connected: ${e.gamepad?.id ?? 'unknown'}${e.gamepad?.mapping === 'standard' ? '' : ' (not standard mapping: check Settings)'}`, 'info'));
window.addEventListener('gamepaddisconnected', (e) => toast(`Gamepad disconnected: ${e.gamepad?.id ?? ''} — input paused`, 'warn'));

// Handle for tests and for the curious (read-only use).
window.coopTeleop = {
  conn, settings, view, world, input, selection, dock, timeline,
  get state() { return state; },
  get hello() { return hello; },
  get role() { return uiRole; },
  get errors() { return conn.errors; },
};

buildHeader();

