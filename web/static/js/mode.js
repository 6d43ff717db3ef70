// mode.js — the mode banner: the group number and the paper's name, the targets, the position
// in the cycle (`index+1 / count`) and inside the group, the six groups with the current one
// highlighted and absent ones greyed (clickable for the operator: direct group selection), and
// one line saying what the sticks do in this mode.

import { el, setText, setClass, count } from './ui.js';

/** Short names for the group strip. */
const SHORT = {
  1: 'Individual', 2: 'Base about fixed object', 3: 'Base carries object',
  4: 'Cooperative', 5: 'Bases carry object', 6: 'Bases about fixed object',
};

/**
 * One line on what the sticks do now.
 * @param {object} mode the state's mode
 * @param {object} options the state's options {translation_axes, rotation_axes}
 * @param {Map<string, object>} parts part id → {kind:'arm'|'base', cfg}
 */
export function explain(mode, options, parts) {
  const t = mode.targets ?? [];
  const lead = mode.leader ?? t[0];
  const driving = (id) => {
    const p = parts.get(id);
    const holo = p?.cfg?.kind !== 'skid_steer';
    return holo
      ? `Left stick drives ${id} (forward/back, sideways) · right stick ◀▶ turns`
      : `Left stick ▲▼ drives ${id} forward/back (skid-steer: no sideways) · right stick ◀▶ turns`;
  };
  switch (mode.group) {
    case 1: {
      const p = parts.get(t[0]);
      if (!p) return '';
      if (p.kind === 'arm') {
        return `Left stick + RT/LT move ${t[0]}'s end effector (world x/y/z) · right stick + D-pad ◀▶ turn it (yaw/pitch/roll) · nothing else moves`;
      }
      return `${driving(t[0])} · nothing else moves`;
    }
    case 2:
      return `${driving(lead)} · the object stays fixed in the world; the grasping arms compensate`;
    case 3:
      return `${driving(lead)} · the object moves rigidly with it; the other grasping arms follow it`;
    case 4: {
      const tr = options?.translation_axes === 'local' ? 'object' : 'world';
      const rot = options?.rotation_axes === 'world' ? 'world' : 'object';
      return `Left stick + RT/LT move the object (${tr} axes) · right stick + D-pad ◀▶ rotate it about its centre (${rot} axes, X toggles) · bases stand still`;
    }
    case 5:
      return `${driving(lead)} as leader · the other bases keep formation and carry the object with it`;
    case 6:
      return `${driving(lead)} as leader · the others keep formation; the object stays fixed in the world, the arms compensate`;
    default:
      return '';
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
    this.groupsInfo = groups;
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
        el('span', { class: 'chip-name', text: SHORT[g.group] ?? g.name }),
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
      this.targets.replaceChildren(...mode.targets.map((t) => el('span', {
        class: `target-chip${mode.group >= 5 && t === mode.leader ? ' leader' : ''}`,
        text: mode.group >= 5 && t === mode.leader ? `${t} · leader` : t,
      })));
    }
    setText(this.position, `mode ${count(mode.index + 1)} / ${count(mode.count)}`);
    setText(this.inGroup, `target ${count(mode.group_index + 1)} / ${count(mode.group_count)} in group ${mode.group}`);
    setText(this.explain, explain(mode, options, parts));
    for (const { g, node } of this.groups) setClass(node, 'current', g.group === mode.group);
  }
}
