// mode.js — the mode banner: the group number and the paper's name, the targets, the position
// in the cycle (`index+1 / count`) and inside the group, the six groups with the current one
// highlighted and absent ones greyed (clickable for the operator: direct group selection), and
// one line saying what the sticks do in this mode. What a group does comes from its traits in
// `hello.groups` (rules.js), never from its number.

import { el, setText, setClass, count } from './ui.js';
import { traitsOf } from './rules.js';

/** A short name for the group strip, from what the group moves (null: use the paper's name). */
function shortName(t) {
  if (t.stick === 'target') return 'Individual';
  if (t.stick === 'object_twist') return 'Cooperative';
  const several = t.targets === 'bases';
  const who = several ? 'Bases' : 'Base';
  if (t.object === 'carried') return `${who} ${several ? 'carry' : 'carries'} object`;
  if (t.object === 'fixed') return `${who} about fixed object`;
  return null;
}

/** What moves in a group, in a few words (the help's table). */
export function whatMoves(t) {
  if (t.stick === 'target') return 'one arm (EE in world axes) or one base (body velocity)';
  if (t.stick === 'object_twist') return `${t.min_targets} or more arms move the object together`;
  const who = t.targets === 'bases' ? 'several bases move in formation' : 'one base moves';
  if (t.object === 'carried') return `${who}, carrying the object`;
  if (t.object === 'fixed') return `${who}, the object stays fixed`;
  return who;
}

/** What the left and right sticks do to a base `id` (holonomic or skid-steer). */
function driving(id, parts) {
  const holo = parts.get(id)?.cfg?.kind !== 'skid_steer';
  return holo
    ? `Left stick drives ${id} (forward/back, sideways) · right stick ◀▶ turns`
    : `Left stick ▲▼ drives ${id} forward/back (skid-steer: no sideways) · right stick ◀▶ turns`;
}

/** The sticks drive one part: the targeted arm's end effector or the targeted base. */
function explainTarget(id, parts) {
  const p = parts.get(id);
  if (!p) return '';
  if (p.kind === 'arm') {
    return `Left stick + RT/LT move ${id}'s end effector (world x/y/z) · right stick + D-pad ◀▶ turn it (yaw/pitch/roll) · nothing else moves`;
  }
  return `${driving(id, parts)} · nothing else moves`;
}

/** The sticks move the object (a twist), in the axes the options say. */
function explainTwist(options) {
  const tr = options?.translation_axes === 'local' ? 'object' : 'world';
  const rot = options?.rotation_axes === 'world' ? 'world' : 'object';
  return `Left stick + RT/LT move the object (${tr} axes) · right stick + D-pad ◀▶ rotate it about its centre (${rot} axes, X toggles) · bases stand still`;
}

/** The sticks drive a base (the leader of a formation when the group has one). */
function explainBase(t, lead, parts) {
  const carried = t.object === 'carried';
  if (t.leader) {
    return `${driving(lead, parts)} as leader · ${carried
      ? 'the other bases keep formation and carry the object with it'
      : 'the others keep formation; the object stays fixed in the world, the arms compensate'}`;
  }
  return `${driving(lead, parts)} · ${carried
    ? 'the object moves rigidly with it; the other grasping arms follow it'
    : 'the object stays fixed in the world; the grasping arms compensate'}`;
}

/**
 * One line on what the sticks do now.
 * @param {object} mode the state's mode
 * @param {object} options the state's options {translation_axes, rotation_axes}
 * @param {Map<string, object>} parts part id → {kind:'arm'|'base', cfg}
 */
export function explain(mode, options, parts) {
  const t = traitsOf(mode.group);
  const targets = mode.targets ?? [];
  switch (t.stick) {
    case 'target': return explainTarget(targets[0], parts);
    case 'object_twist': return explainTwist(options);
    case 'base_velocity': return explainBase(t, mode.leader ?? targets[0], parts);
    default: return '';
  }
}

export class ModeBanner {
  /**
   * @param {HTMLElement} root the #mode-banner element
   * @param {(group:number)=>void} onGroup direct group selection (operator)
   */
  constructor(root, onGroup) {
    this.root = root;
    this.onGroup = onGroup;
    this.number = el('div', { class: 'mode-number', id: 'mode-group', text: '–' });
    this.name = el('div', { class: 'mode-name', id: 'mode-name', text: 'Waiting for the server…' });
    this.targets = el('div', { class: 'mode-targets', id: 'mode-targets' });
    this.position = el('div', { class: 'mode-position', id: 'mode-position' });
    this.inGroup = el('div', { class: 'mode-ingroup', id: 'mode-ingroup' });
    this.explain = el('div', { class: 'mode-explain', id: 'mode-explain' });
    this.strip = el('div', { class: 'group-strip', id: 'group-strip' });
    root.replaceChildren(
      el('div', { class: 'mode-main' },
        this.number,
        el('div', { class: 'mode-text' }, this.name, this.targets),
        el('div', { class: 'mode-count' }, this.position, this.inGroup)),
      this.explain,
      this.strip);
    this.groups = [];
    this.interactive = false;
  }

  /** Builds the group strip from `hello.groups`; interactive for the operator. */
  setGroups(groups, interactive) {
    this.interactive = interactive;
    this.groups = groups.map((g) => {
      const absent = g.count === 0;
      const attrs = {
        class: `group-chip${absent ? ' absent' : ''}`,
        dataset: { group: String(g.group) },
        title: `${g.group}: ${g.name} — ${absent ? 'absent in this system' : `${count(g.count)} mode${g.count === 1 ? '' : 's'}`}`,
      };
      const body = [
        el('span', { class: 'chip-num', text: String(g.group) }),
        el('span', { class: 'chip-name', text: shortName(traitsOf(g.group)) ?? g.name }),
        el('span', { class: 'chip-count', text: absent ? 'absent' : count(g.count) }),
      ];
      const node = interactive && !absent
        ? el('button', { type: 'button', ...attrs, 'data-control': 'group', on: { click: () => this.onGroup(g.group) } }, ...body)
        : el('div', attrs, ...body);
      return { g, node };
    });
    this.strip.replaceChildren(...this.groups.map((x) => x.node));
    if (this.lastState) this.update(...this.lastState);
  }

  update(mode, options, parts) {
    this.lastState = [mode, options, parts];
    setText(this.number, String(mode.group));
    this.root.dataset.group = String(mode.group);
    setText(this.name, mode.name);
    const key = mode.targets.join(',') + '|' + mode.leader;
    if (this.targetsKey !== key) {
      this.targetsKey = key;
      const leads = (t) => traitsOf(mode.group).leader && t === mode.leader;
      this.targets.replaceChildren(...mode.targets.map((t) => el('span', {
        class: `target-chip${leads(t) ? ' leader' : ''}`,
        text: leads(t) ? `${t} · leader` : t,
      })));
    }
    setText(this.position, `mode ${count(mode.index + 1)} / ${count(mode.count)}`);
    setText(this.inGroup, `target ${count(mode.group_index + 1)} / ${count(mode.group_count)} in group ${mode.group}`);
    setText(this.explain, explain(mode, options, parts));
    for (const { g, node } of this.groups) setClass(node, 'current', g.group === mode.group);
  }
}
