// status.js — the status panel: connection and role, round-trip latency, observers, the
// safety state (deadman, e-stop, watchdog, re-arm, freezes), tracking and link per base, which
// part limits the motion and its margin, grasp strain against the strain guard's thresholds
// (hello.control.strain), localisation, and (operator) the input devices with the command rate
// actually sent.

import { el, setText, num, limitMargin } from './ui.js';
import { rule } from './rules.js';
import { distinctLimits, limitHint, limitName, mm, strainLevel } from './verdict.js';

class Row {
  constructor(label, id) {
    this.value = el('span', { class: 'st-value', id });
    this.el = el('div', { class: 'st-row' }, el('span', { class: 'st-label', text: label }), this.value);
  }

  set(text, level = '') {
    setText(this.value, text);
    if (this.value.dataset.level !== level) this.value.dataset.level = level;
  }
}

export class StatusPanel {
  /** @param {{top: HTMLElement, bottom: HTMLElement}} root */
  constructor(root) {
    this.root = root;
    this.rows = {};
    const row = (key, label) => { this.rows[key] = new Row(label, `st-${key}`); return this.rows[key].el; };
    this.tracking = el('div', { class: 'st-list', id: 'st-tracking' });
    this.limits = el('div', { class: 'st-list', id: 'st-limits' });
    this.freeze = el('div', { class: 'st-list', id: 'st-freeze' });
    this.inputSection = el('section', { class: 'st-section', hidden: true },
      el('h3', { text: 'Input' }),
      row('source', 'Source'), row('gamepad', 'Gamepad'), row('rate', 'Commands sent'),
      row('speed', 'Speed scale'), row('axes', 'Object axes'), row('sent', 'Last command'), row('stalls', 'Page stalls'));
    const link = el('section', { class: 'st-section' },
      el('h3', { text: 'Link' }),
      row('conn', 'Connection'), row('role', 'Role'), row('latency', 'Round trip'),
      row('observers', 'Observers'), row('operator', 'Operator'), row('view', 'View'));
    const safety = el('section', { class: 'st-section' },
      el('h3', { text: 'Safety' }),
      row('deadman', 'Deadman'), row('estop', 'E-stop'), row('watchdog', 'Watchdog'),
      row('rearm', 'Re-arm'), row('step', 'Step applied'),
      el('div', { class: 'st-sub', text: 'Limits acting' }), this.limits, this.freeze);
    this.anchor = el('button', {
      class: 'st-anchor', id: 'btn-anchor-odometry', hidden: true, type: 'button',
      text: 'Re-anchor odometry',
      title: 'Take the bases localised by odometry as standing at their start poses again (drive them onto their marks first; refused while anything moves)',
    });
    this.anchor.addEventListener('click', () => this.onAnchor?.());
    const tracking = el('section', { class: 'st-section' },
      el('h3', { text: 'Tracking' }),
      row('localisation', 'Localisation'), this.anchor, this.tracking);
    const object = el('section', { class: 'st-section' },
      el('h3', { text: 'Object' }),
      row('object', 'State'), row('strain', 'Grasp strain'), row('guard', 'Strain guard'));
    // Safety and the object first; the unit list sits between (index.html), the rest below it.
    root.top.replaceChildren(safety, object);
    root.bottom.replaceChildren(tracking, link, this.inputSection);
  }

  /**
   * The operator's "Re-anchor odometry" button, shown when some base of `system` is localised
   * by odometry (hello: `localised_by`) and `onAnchor` is given.
   * @param {object|null} system hello.system @param {(() => void)|null} onAnchor
   */
  setAnchor(system, onAnchor) {
    // Bases localised by odometry drift: every page flags them, only the operator re-anchors.
    this.odometry = new Set((system?.units ?? []).filter((u) => u.base?.localised_by === 'odometry').map((u) => u.id));
    this.tkey = null;
    this.onAnchor = this.odometry.size ? onAnchor : null;
    this.anchor.hidden = !this.onAnchor;
  }

  /** @param {import('./connection.js').Connection} conn @param {string|null} uiRole */
  showConnection(conn, uiRole, view) {
    const r = this.rows;
    if (view) r.view.set(`${Math.round(view.fps)} fps · ${Math.round(view.scale * 100)} % resolution`, view.fps < 8 ? 'warn' : '');
    if (conn.status === 'open') r.conn.set('connected', 'ok');
    else if (conn.status === 'connecting') r.conn.set('connecting…', 'warn');
    else {
      const wait = Math.max(0, (conn.retryAt - performance.now()) / 1000);
      r.conn.set(`lost · retry in ${num(wait, 1)} s (attempt ${conn.attempt})`, 'danger');
    }
    r.role.set(uiRole ? uiRole.toUpperCase() : '—', uiRole === 'operator' ? 'ok' : 'muted');
    const rtt = conn.rtt;
    if (rtt.last === null || conn.status !== 'open') r.latency.set('—', 'muted');
    else r.latency.set(`${num(rtt.last, 0)} ms (avg ${num(rtt.avg, 0)})`, rtt.avg > 150 ? 'warn' : 'ok');
  }

  /**
   * @param {object} s state
   * @param {object} ctx { mySession, local: {deadmanInput, paused} | null }
   */
  update(s, ctx) {
    const op = s.operator ?? {};
    this.showClients(s, op, ctx.mySession);
    this.showSafety(s.safety, op, ctx.local);
    this.showLimits(s.safety.limits ?? []);
    this.showFreeze(s.safety.freeze ?? []);
    this.showTracking(s);
    this.showObject(s.object);
  }

  /** Observers, and who operates. */
  showClients(s, op, mySession) {
    const r = this.rows;
    r.observers.set(String(s.clients?.observers ?? '—'));
    if (!op.connected) r.operator.set('nobody operates', 'muted');
    else if (op.session === mySession) r.operator.set('this page', 'ok');
    else r.operator.set(`session ${op.session}`);
  }

  /** Deadman (the server's and this page's), e-stop, watchdog (with its time), re-arm, step applied. */
  showSafety(sf, op, local) {
    const r = this.rows;
    if (sf.deadman) r.deadman.set(sf.rearm ? 'HELD — not armed' : 'HELD · enabled', sf.rearm ? 'warn' : 'ok');
    else if (local?.deadmanInput) r.deadman.set(local.paused ? 'held here · paused' : 'held here', 'warn');
    else r.deadman.set('released', 'muted');
    r.estop.set(sf.estop ? 'LATCHED' : 'clear', sf.estop ? 'danger' : 'ok');
    const watchdog = rule('control.watchdog_s');
    r.watchdog.set(sf.watchdog ? (op.connected ? `TRIPPED · commands late (> ${watchdog} s)` : 'tripped · no commands') : `ok (limit ${watchdog} s)`,
      sf.watchdog ? (op.connected ? 'warn' : 'muted') : 'ok');
    if (!op.connected) r.rearm.set('— (no operator)', 'muted');
    else r.rearm.set(sf.rearm ? 'release and press the deadman' : 'armed', sf.rearm ? 'warn' : 'ok');
    const scale = Number.isFinite(sf.step_scale) ? sf.step_scale : 1;
    r.step.set(`${Math.round(scale * 100)} %`, scale < 0.999 ? 'warn' : 'ok');
  }

  /** The limits acting (one per part and kind): part, kind, margin in its unit, what frees it. */
  showLimits(raw) {
    const limits = distinctLimits(raw);
    const lkey = limits.map((l) => `${l.part}:${l.kind}:${limitMargin(l)}`).join('|');
    if (this.lkey === lkey) return;
    this.lkey = lkey;
    this.limits.replaceChildren(...(limits.length
      ? limits.map((l) => el('div', { class: 'st-item', dataset: { level: 'warn' } },
        el('b', { text: l.part }), ` ${limitName(l.kind)} · ${limitMargin(l)}`,
        el('div', { class: 'st-hint', text: limitHint(l.kind) })))
      : [el('div', { class: 'st-item', dataset: { level: 'muted' }, text: 'none' })]));
  }

  /** Why cooperative motion is frozen, if it is. */
  showFreeze(freeze) {
    const fkey = freeze.map((f) => f.message).join('|');
    if (this.fkey === fkey) return;
    this.fkey = fkey;
    this.freeze.replaceChildren(...freeze.map((f) => el('div', { class: 'st-item', dataset: { level: 'danger' }, text: `frozen: ${f.message}` })));
  }

  /** The localisation link, and each base's tracking and link. */
  showTracking(s) {
    const r = this.rows;
    const loc = s.localisation;
    // Odometry drifts: localised, but not to be trusted like motion capture.
    const drifting = this.odometry?.size > 0;
    if (loc) r.localisation.set(`${loc.up ? 'up' : 'DOWN'} · ${loc.detail ?? loc.kind}`, loc.up ? (drifting ? 'warn' : 'ok') : 'danger');
    const bases = s.robots.filter((x) => x.base);
    const tkey = bases.map((x) => `${x.id}:${x.base.tracked}:${x.base.link?.up}`).join('|');
    if (this.tkey !== tkey) {
      this.tkey = tkey;
      this.tracking.replaceChildren(...(bases.length ? bases.map((x) => {
        const ok = x.base.tracked;
        const link = x.base.link?.up !== false;
        const odom = this.odometry?.has(x.id);
        const level = !ok || !link ? 'danger' : odom ? 'warn' : 'ok';
        return el('div', { class: 'st-item', dataset: { level, base: x.id } },
          el('b', { text: `${x.id}.base` }), ` ${ok ? 'tracked' : 'UNTRACKED'}${odom ? ' · odometry (drifting)' : ''}${link ? '' : ' · link down'}`);
      }) : [el('div', { class: 'st-item', dataset: { level: 'muted' }, text: 'no mobile bases' })]));
    }
    if (!s.safety.tracking_ok) r.localisation.set('a base this mode needs is not localised', 'danger');
  }

  /** The object, its grasp strain against the strain guard's thresholds, and the thresholds. */
  showObject(o) {
    const r = this.rows;
    const warnAt = rule('control.strain.warn_m');
    const freezeAt = rule('control.strain.freeze_m');
    r.guard.set(`warn ${mm(warnAt)} · freeze ${mm(freezeAt)}`, 'muted');
    if (!o) {
      r.object.set('none', 'muted');
      r.strain.set('—', 'muted');
      return;
    }
    r.object.set(`${o.held ? 'held' : 'preview'} · ⌀ ${num(o.diameter, 3)} m · ${o.grasp.length} arms`, o.held ? 'ok' : 'muted');
    const strain = o.grasp_strain;
    const level = { none: 'muted', ok: 'ok', warn: 'warn', freeze: 'danger' }[strainLevel(o)];
    r.strain.set(`${num(strain * 1000, 2)} mm (${o.strain_source})`, level);
  }

  /** @param {object|null} info { source, pad, rate, rateWanted, speed, precision, axes, sent, stalls } */
  showInput(info) {
    this.inputSection.hidden = !info;
    if (!info) return;
    const r = this.rows;
    r.source.set(info.source === 'server_gamepad' ? 'server gamepad' : 'this browser', info.source === 'browser' ? 'ok' : 'warn');
    r.gamepad.set(info.pad ? `${info.pad.slice(0, 34)}${info.pad.length > 34 ? '…' : ''}${info.standard ? '' : ' (non-standard!)'}` : 'none (keys / on-screen)', info.pad ? (info.standard ? 'ok' : 'warn') : 'muted');
    r.rate.set(`${info.rate} / ${info.rateWanted} Hz`, info.rate >= 0.8 * info.rateWanted ? 'ok' : 'warn');
    r.speed.set(`${Math.round(info.speed * 100)} %${info.precision ? ' · precision ×0.25' : ''}`);
    r.axes.set(`translate ${info.axes?.translation_axes ?? '—'} · rotate ${info.axes?.rotation_axes === 'local' ? 'object' : info.axes?.rotation_axes ?? '—'}`);
    r.stalls.set(info.stalls ? `${info.stalls} commands zeroed (page too slow)` : 'none', info.stalls ? 'warn' : 'ok');
    r.sent.set(`${info.sent.deadman ? 'enabled' : 'disabled'} [${info.sent.axes.map((v) => num(v, 2)).join(' ')}]`, info.sent.deadman ? 'ok' : 'muted');
  }
}
