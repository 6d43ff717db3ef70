// connection.js — the WebSocket link to the server: role negotiation (operator with the token,
// or observer), claim/release, automatic reconnection with exponential backoff, ping/pong
// round-trip measurement, and detection of a silent (stale) connection. Emits DOM events:
// `status`, `hello`, `state`, `event`, `role`, `error`, `pong` and a replay's `playback`
// (CustomEvent, payload in `detail`).

const PING_EVERY_MS = 1000;
const STALE_AFTER_MS = 3000;
const BACKOFF_MIN_MS = 500;
const BACKOFF_MAX_MS = 10000;

export class Connection extends EventTarget {
  /**
   * @param {object} o
   * @param {string|null} o.token operator token, or null to observe
   * @param {boolean} o.takeover take the operator role on the first connect
   */
  constructor({ token = null, takeover = false } = {}) {
    super();
    this.token = token;
    this.wantOperator = Boolean(token);
    this.takeoverOnce = takeover;
    this.ws = null;
    /** 'idle' | 'connecting' | 'open' | 'reconnecting' */
    this.status = 'idle';
    /** 'operator' | 'observer' | null (not connected) */
    this.role = null;
    this.session = null;
    this.hello = null;
    this.attempt = 0;
    this.retryAt = 0;
    this.retryTimer = null;
    this.pingTimer = null;
    this.lastMessageAt = 0;
    this.rtt = { last: null, avg: null };
    this.errors = [];
    this.connects = 0;
  }

  /** The WebSocket URL for the wanted role. */
  url() {
    const scheme = location.protocol === 'https:' ? 'wss' : 'ws';
    const q = new URLSearchParams();
    if (this.wantOperator && this.token) {
      q.set('role', 'operator');
      q.set('token', this.token);
      if (this.takeoverOnce) q.set('takeover', '1');
    } else {
      q.set('role', 'observer');
    }
    return `${scheme}://${location.host}/ws?${q}`;
  }

  emit(type, detail) {
    this.dispatchEvent(new CustomEvent(type, { detail }));
  }

  setStatus(status) {
    this.status = status;
    this.emit('status', { status, attempt: this.attempt, retryAt: this.retryAt });
  }

  connect() {
    clearTimeout(this.retryTimer);
    this.retryTimer = null;
    this.setStatus(this.attempt === 0 ? 'connecting' : 'reconnecting');
    let ws;
    try {
      ws = new WebSocket(this.url());
    } catch (e) {
      this.scheduleRetry();
      return;
    }
    this.takeoverOnce = false;
    this.ws = ws;
    ws.onopen = () => {
      this.lastMessageAt = performance.now();
      this.startPings();
    };
    ws.onmessage = (ev) => this.onMessage(ev.data);
    ws.onclose = () => { if (this.ws === ws) this.dropped(); };
    ws.onerror = () => { /* onclose follows */ };
  }

  dropped() {
    const ws = this.ws;
    this.ws = null;
    if (ws) {
      ws.onopen = ws.onmessage = ws.onclose = ws.onerror = null;
      try { ws.close(); } catch { /* already closed */ }
    }
    clearInterval(this.pingTimer);
    this.pingTimer = null;
    const wasRole = this.role;
    this.role = null;
    if (wasRole) this.emit('role', { role: null, reason: 'disconnected' });
    this.scheduleRetry();
  }

  scheduleRetry() {
    this.attempt += 1;
    const base = Math.min(BACKOFF_MAX_MS, BACKOFF_MIN_MS * 2 ** (this.attempt - 1));
    const delay = base * (0.8 + 0.4 * Math.random());
    this.retryAt = performance.now() + delay;
    this.setStatus('reconnecting');
    this.retryTimer = setTimeout(() => this.connect(), delay);
  }

  /** Skips the backoff wait. */
  retryNow() {
    if (this.status === 'open') return;
    if (this.ws) this.dropped();
    clearTimeout(this.retryTimer);
    this.connect();
  }

  startPings() {
    clearInterval(this.pingTimer);
    this.ping();
    this.pingTimer = setInterval(() => {
      if (performance.now() - this.lastMessageAt > STALE_AFTER_MS) {
        this.emit('error', { code: 'stale', message: 'no message from the server for 3 s: reconnecting' });
        this.dropped();
        return;
      }
      this.ping();
    }, PING_EVERY_MS);
  }

  ping() {
    this.send({ type: 'ping', t: performance.now() });
  }

  onMessage(text) {
    this.lastMessageAt = performance.now();
    let m;
    try { m = JSON.parse(text); } catch { return; }
    switch (m.type) {
      case 'hello':
        this.hello = m;
        this.session = m.session;
        this.role = m.role;
        this.attempt = 0;
        this.connects += 1;
        this.setStatus('open');
        this.emit('hello', m);
        this.emit('role', { role: m.role, reason: 'connected' });
        break;
      case 'state':
        this.emit('state', m);
        break;
      case 'event':
        this.emit('event', m);
        break;
      case 'pong': {
        if (typeof m.t === 'number') {
          const rtt = performance.now() - m.t;
          this.rtt.last = rtt;
          this.rtt.avg = this.rtt.avg === null ? rtt : this.rtt.avg * 0.8 + rtt * 0.2;
        }
        this.emit('pong', m);
        break;
      }
      case 'role':
        this.role = m.role;
        if (m.reason === 'taken_over' || m.reason === 'released') this.wantOperator = false;
        if (m.reason === 'claimed') this.wantOperator = true;
        this.emit('role', { role: m.role, reason: m.reason, message: m.message });
        break;
      case 'playback':
        this.emit('playback', m);
        break;
      case 'error':
        this.errors.push({ code: m.code, message: m.message, at: Date.now() });
        if (this.errors.length > 50) this.errors.shift();
        if (m.code === 'unauthorized') this.wantOperator = false;
        this.emit('error', m);
        break;
      default:
        break;
    }
  }

  /** Sends one message; false when not connected. */
  send(obj) {
    const ws = this.ws;
    if (!ws || ws.readyState !== WebSocket.OPEN) return false;
    ws.send(JSON.stringify(obj));
    return true;
  }

  /** Asks for the operator role on this connection (observers). */
  claim(token, takeover) {
    this.token = token;
    return this.send({ type: 'claim', token, takeover: Boolean(takeover) });
  }

  /** Gives the operator role up (this connection stays as an observer). */
  release() {
    this.wantOperator = false;
    return this.send({ type: 'release' });
  }
}
