// link.worker.js — runs the WebSocket link off the page's main thread (a module worker), so the
// operator's command stream keeps its steady rate however long the page takes to render a frame
// (software-rendered big screens, busy machines). It owns the Connection, forwards its events to
// the page (coalescing `state`: the page gets the newest one when it is ready), and from the
// first `hello` on sends `command` at the server's command rate (hello.server.command_rate_hz)
// from the latest input the page posted. An input older than the server's watchdog period
// (hello.control.watchdog_s: the page stalled) is replaced by a zero command with the deadman
// released, so a frozen page never keeps a robot moving.

import { Connection } from './connection.js';
import { field } from './rules.js';

let periodMs = null;
let conn = null;
let input = { axes: [0, 0, 0, 0, 0, 0], deadman: false, at: 0 };
let enabled = false;
let staleMs = null;
let seq = 0;
const sent = [];
let stateWaiting = null;
let stateInFlight = false;
let staleCount = 0;

function post(type, detail) { self.postMessage({ type, detail }); }

function snapshot() {
  return {
    status: conn.status, role: conn.role, session: conn.session, attempt: conn.attempt,
    retryIn: Math.max(0, conn.retryAt - performance.now()), rtt: conn.rtt, token: conn.token,
    wantOperator: conn.wantOperator, rate: rate(), staleCount,
  };
}

function rate() {
  const now = performance.now();
  while (sent.length && now - sent[0] > 1000) sent.shift();
  return sent.length;
}

function sendCommand(force) {
  if (!conn || !enabled || conn.role !== 'operator') return;
  const fresh = performance.now() - input.at <= staleMs;
  if (!fresh && input.deadman) staleCount += 1;
  const deadman = fresh && input.deadman;
  const axes = deadman ? input.axes : [0, 0, 0, 0, 0, 0];
  seq += 1;
  // `t`: our send time, so the server can tell a command that sat in a buffer from a fresh one.
  if (conn.send({ type: 'command', seq, axes, deadman, t: performance.now() / 1000 })) sent.push(performance.now());
  if (force) post('link', snapshot());
}

function start({ token, takeover }) {
  conn = new Connection({ token, takeover });
  for (const type of ['status', 'hello', 'role', 'error', 'pong', 'event', 'playback']) {
    conn.addEventListener(type, (e) => {
      if (type === 'hello') follow(e.detail);
      post('link', snapshot());
      post(type, e.detail);
    });
  }
  conn.addEventListener('state', (e) => {
    if (stateInFlight) { stateWaiting = e.detail; return; }
    stateInFlight = true;
    post('state', e.detail);
  });
  conn.connect();
  setInterval(() => post('link', snapshot()), 250);
}

/** Takes the watchdog and the command rate of a `hello`; the first one starts the stream. */
function follow(hello) {
  staleMs = field(hello, 'control.watchdog_s') * 1000;
  const first = periodMs === null;
  periodMs = 1000 / field(hello, 'server.command_rate_hz');
  if (first) stream();
}

/** Sends a command every `periodMs`, steadily (a late slot is not made up in a burst). */
function stream() {
  let next = performance.now();
  const loop = () => {
    sendCommand(false);
    next += periodMs;
    const now = performance.now();
    if (next < now - 5 * periodMs) next = now;
    setTimeout(loop, Math.max(0, next - now));
  };
  loop();
}

self.onmessage = (e) => {
  const m = e.data;
  switch (m.op) {
    case 'start': start(m); break;
    case 'input':
      input = { axes: m.axes, deadman: m.deadman, at: performance.now() };
      enabled = m.enabled;
      if (m.now) sendCommand(true);
      break;
    case 'ack':
      if (stateWaiting) { const s = stateWaiting; stateWaiting = null; post('state', s); } else stateInFlight = false;
      break;
    case 'send': {
      const ok = conn?.send(m.msg) ?? false;
      if (!ok) post('error', { code: 'not_connected', message: `not connected: \`${m.msg?.type}\` was not sent` });
      break;
    }
    case 'claim': conn?.claim(m.token, m.takeover); break;
    case 'release': conn?.release(); break;
    case 'retry': conn?.retryNow(); break;
    case 'drop': conn?.dropped(); break;
    default: break;
  }
};
