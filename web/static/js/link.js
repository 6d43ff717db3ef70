// link.js — the page's side of the WebSocket link that runs in link.worker.js: the same fields
// and events as a Connection (`status`, `hello`, `state`, `event`, `role`, `error`, `pong`,
// `playback`), plus
// `setInput()` for the command stream the worker sends at the server's command rate.

export class Link extends EventTarget {
  constructor({ token = null, takeover = false } = {}) {
    super();
    this.status = 'connecting';
    this.role = null;
    this.session = null;
    this.attempt = 0;
    this.retryAt = 0;
    this.rtt = { last: null, avg: null };
    this.token = token;
    this.rate = 0;
    this.errors = [];
    this.hello = null;
    this.worker = new Worker(new URL('./link.worker.js', import.meta.url), { type: 'module', name: 'coop-teleop-link' });
    this.worker.onmessage = (e) => this.onMessage(e.data);
    this.worker.onerror = (e) => {
      this.dispatchEvent(new CustomEvent('error', { detail: { code: 'worker', message: `link worker failed: ${e.message ?? 'unknown error'}` } }));
    };
    this.worker.postMessage({ op: 'start', token, takeover });
  }

  onMessage({ type, detail }) {
    if (type === 'link') {
      Object.assign(this, {
        status: detail.status, role: detail.role, session: detail.session, attempt: detail.attempt,
        retryAt: performance.now() + detail.retryIn, rtt: detail.rtt, token: detail.token, rate: detail.rate,
        staleCount: detail.staleCount,
      });
      return;
    }
    if (type === 'hello') this.hello = detail;
    if (type === 'error') {
      this.errors.push({ code: detail.code, message: detail.message, at: Date.now() });
      if (this.errors.length > 50) this.errors.shift();
    }
    if (type === 'state') {
      try {
        this.dispatchEvent(new CustomEvent('state', { detail }));
      } finally {
        this.worker.postMessage({ op: 'ack' });
      }
      return;
    }
    this.dispatchEvent(new CustomEvent(type, { detail }));
  }

  /** Sends a message on the socket (false when not connected, as far as the page knows). */
  send(msg) {
    if (this.status !== 'open') return false;
    this.worker.postMessage({ op: 'send', msg });
    return true;
  }

  /** The operator's current input; `now` sends a command at once (pause, release). */
  setInput(axes, deadman, enabled, now = false) {
    this.worker.postMessage({ op: 'input', axes, deadman, enabled, now });
  }

  claim(token, takeover) {
    if (this.status !== 'open') return false;
    this.token = token;
    this.worker.postMessage({ op: 'claim', token, takeover: Boolean(takeover) });
    return true;
  }

  release() { this.worker.postMessage({ op: 'release' }); return true; }

  retryNow() { this.worker.postMessage({ op: 'retry' }); }

  /** Drops the socket as if the network failed (the link then reconnects): for tests. */
  simulateDrop() { this.worker.postMessage({ op: 'drop' }); }
}
