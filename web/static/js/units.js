// units.js — direct mode selection and the unit list. Clicking a unit (in the 3D view or in the
// list) sets the target set of the current group, as the group's traits (rules.js) say: a group
// of one part takes the clicked arm or base; a group of one base the unit's base; a group of arms
// or bases toggles the unit's arm or base into a pending set (the first picked leads where the
// group has a leader), then Apply sends it. The list shows every unit with its parts' state.

import { el, setText, num, toast } from './ui.js';
import { takesSet, traitsOf } from './rules.js';

/** The part kind ('arm' | 'base') a group of `targets` "base", "arms" or "bases" takes. */
function partKind(t) { return t.targets === 'arms' ? 'arm' : 'base'; }

/** What a click on a unit picks in a group (for the help). */
export function pickText(t) {
  if (t.targets === 'part') return 'the clicked arm or base';
  if (!takesSet(t)) return 'its base';
  return `click to build a set of ${t.targets}${t.leader ? ' (the first picked leads)' : ''}, then Apply`;
}

export class Selection extends EventTarget {
  /** @param {(msg:object)=>boolean} send */
  constructor(send) {
    super();
    this.send = send;
    this.pending = [];
    this.group = null;
    this.units = new Map();
  }

  setSystem(system) {
    this.units = new Map(system.units.map((u) => [u.id, u]));
    this.clear();
  }

  changed() { this.dispatchEvent(new Event('change')); }

  /** The mode changed: a pending set only lives inside its group. */
  follow(mode) {
    if (this.group !== null && mode.group !== this.group) this.clear();
    this.mode = mode;
  }

  clear() {
    if (this.pending.length === 0 && this.group === null) return;
    this.pending = [];
    this.group = null;
    this.changed();
  }

  /** A click on `unit` (`part`: 'arm' | 'base' | undefined = whichever fits the group). */
  pick(unitId, part) {
    const u = this.units.get(unitId);
    const mode = this.mode;
    if (!u || !mode) return;
    const g = mode.group;
    const t = traitsOf(g);
    if (t.targets === 'part') {
      const p = (part && u[part]) ? u[part] : (u.arm ?? u.base);
      this.send({ type: 'select', group: g, targets: [p.id] });
      return;
    }
    const kind = partKind(t);
    const id = u[kind]?.id;
    if (!id) {
      toast(`${unitId} has no ${kind === 'arm' ? 'arm' : 'mobile base'}: group ${g} needs ${kind}s`, 'warn');
      return;
    }
    if (!takesSet(t)) {
      this.send({ type: 'select', group: g, targets: [id] });
      return;
    }
    if (this.group !== g) { this.pending = []; this.group = g; }
    const i = this.pending.indexOf(id);
    if (i >= 0) this.pending.splice(i, 1);
    else this.pending.push(id);
    this.changed();
  }

  /** Seeds the pending set with the current targets (to edit them). */
  editCurrent() {
    if (!this.mode || !takesSet(traitsOf(this.mode.group))) return;
    this.group = this.mode.group;
    this.pending = [...this.mode.targets];
    this.changed();
  }

  apply() {
    const g = this.group;
    if (g === null) return;
    const t = traitsOf(g);
    if (this.pending.length < t.min_targets) {
      toast(`group ${g} needs at least ${t.min_targets} ${t.targets}`, 'warn');
      return;
    }
    if (this.send({ type: 'select', group: g, targets: [...this.pending] })) this.clear();
  }
}

/** The bar above the deck in groups that take a set: what is picked, Apply / Clear. */
export class PendingBar {
  constructor(root, selection) {
    this.root = root;
    this.sel = selection;
    this.text = el('span', { class: 'pending-text', id: 'pending-text' });
    this.applyBtn = el('button', { type: 'button', class: 'btn btn-primary', id: 'btn-apply', 'data-control': 'apply', on: { click: () => selection.apply() } }, 'Apply');
    this.clearBtn = el('button', { type: 'button', class: 'btn', id: 'btn-clear', 'data-control': 'clear', on: { click: () => selection.clear() } }, 'Clear');
    this.editBtn = el('button', { type: 'button', class: 'btn', id: 'btn-edit', 'data-control': 'edit', on: { click: () => selection.editCurrent() } }, 'Edit current');
    root.replaceChildren(this.text, this.editBtn, this.applyBtn, this.clearBtn);
  }

  update(mode) {
    const t = mode ? traitsOf(mode.group) : null;
    // A group with a single possible set and no leader to choose has nothing to pick: the bar
    // would only hide the view.
    const show = Boolean(t && takesSet(t)) && (mode.group_count > 1 || t.leader);
    this.root.hidden = !show;
    if (!show) return;
    const what = t.targets;
    const min = t.min_targets;
    const p = this.sel.group === mode.group ? this.sel.pending : [];
    if (p.length === 0) {
      setText(this.text, `Pick ${what} (${min} or more${t.leader ? ', first leads' : ''}) in the view or list, then Apply`);
    } else {
      setText(this.text, `Picked ${p.length} ${what}: ${p.join(', ')}${t.leader ? ` — ${p[0]} leads` : ''}${p.length < min ? ` — pick at least ${min - p.length} more` : ''}`);
    }
    this.applyBtn.disabled = p.length < min;
    this.clearBtn.disabled = p.length === 0;
  }
}

export class UnitList {
  /**
   * @param {HTMLElement} root
   * @param {(unit:string, part:string)=>void} onPick
   */
  constructor(root, onPick) {
    this.root = root;
    this.onPick = onPick;
    this.rows = new Map();
  }

  setSystem(system, interactive) {
    this.interactive = interactive;
    this.rows.clear();
    const list = system.units.map((u) => {
      const chip = (part) => {
        if (!u[part]) return null;
        const attrs = { class: 'part-chip', dataset: { part: u[part].id } };
        const body = [el('span', { class: 'part-name', text: part }), el('span', { class: 'part-info' })];
        return interactive
          ? el('button', { type: 'button', ...attrs, 'data-control': 'pick', title: `select ${u[part].id}`, on: { click: () => this.onPick(u.id, part) } }, ...body)
          : el('span', attrs, ...body);
      };
      const arm = chip('arm');
      const base = chip('base');
      const kind = [u.base ? u.base.kind.replace('_', '-') : 'fixed', u.arm ? `${u.arm.dof ?? '?'}-DoF arm` : 'no arm'].join(' · ');
      const row = el('div', { class: 'unit-row', dataset: { unit: u.id } },
        el('div', { class: 'unit-head' }, el('b', { text: u.id }), el('span', { class: 'unit-kind', text: kind })),
        el('div', { class: 'unit-label', text: u.label ?? '' }),
        el('div', { class: 'unit-parts' }, arm, base));
      this.rows.set(u.id, { row, arm, base });
      return row;
    });
    this.root.replaceChildren(...list);
  }

  update(s, pending) {
    const targets = new Set(s.mode.targets);
    const grasp = new Set(s.mode.grasp ?? []);
    const limited = new Set((s.safety.limits ?? []).map((l) => l.part));
    const pend = new Set(pending);
    const t = traitsOf(s.mode.group);
    for (const r of s.robots) {
      const row = this.rows.get(r.id);
      if (!row) continue;
      const paint = (chip, data, id, info, danger) => {
        if (!chip) return;
        chip.classList.toggle('target', targets.has(id));
        chip.classList.toggle('leader', t.leader && s.mode.leader === id);
        chip.classList.toggle('pending', pend.has(id));
        chip.classList.toggle('grasp', t.cooperative && grasp.has(id));
        chip.classList.toggle('danger', danger || limited.has(id));
        setText(chip.lastChild, info);
      };
      if (r.arm) {
        const m = r.arm.reach_margin;
        paint(row.arm, r.arm, `${r.id}.arm`, r.arm.link?.up === false ? 'link down' : `reach ${num(m, 2)} m`, r.arm.link?.up === false || (Number.isFinite(m) && m < 0));
      }
      if (r.base) {
        const moving = r.base.cmd.some((v) => Math.abs(v) > 1e-6);
        const info = !r.base.tracked ? 'untracked' : r.base.link?.up === false ? 'link down' : moving ? 'moving' : 'tracked';
        paint(row.base, r.base, `${r.id}.base`, info, !r.base.tracked || r.base.link?.up === false);
      }
      row.row.classList.toggle('target', [...targets].some((t) => t.startsWith(`${r.id}.`)));
    }
  }
}
