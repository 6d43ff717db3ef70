// grippers.js — the operator's grippers: which grippers the current mode targets (the targeted
// arms, and the arm of a targeted base's unit, as the server's gamepad toggle picks them), the
// messages that toggle them, a deck button per targeted gripper (≥ 44 px), a line per gripper
// in the side panel, and the jaws drawn on each end effector. Whether an arm has a gripper is
// `hello.system.units[].arm.gripper`; what it does is `state.robots[].arm.gripper`: the server
// decides what may open or close (it refuses, with a reason, what it must not do).

import { el, setText } from './ui.js';

/** A gripper counts as closed: commanded to close, or closed without a command yet. */
export function isClosed(g) {
  return g?.commanded === 'close' || (g?.commanded == null && g?.state === 'closed');
}

/** Arm part ids with a gripper that the mode targets, in unit order. */
export function targetedGrippers(state, system) {
  if (!state || !system) return [];
  const targets = new Set(state.mode?.targets ?? []);
  return system.units
    .filter((u) => u.arm?.gripper && (targets.has(u.arm.id) || (u.base && targets.has(u.base.id))))
    .map((u) => u.arm.id);
}

/** The `gripper` messages of the toggle: close them all, or open them all when all are closed. */
export function toggleMessages(state, system) {
  const arms = targetedGrippers(state, system);
  const byArm = gripperMap(state, system);
  const close = !arms.every((id) => isClosed(byArm.get(id)));
  return arms.map((arm) => ({ type: 'gripper', arm, close }));
}

function gripperMap(state, system) {
  const m = new Map();
  (state?.robots ?? []).forEach((r, i) => {
    const arm = system?.units[i]?.arm;
    if (arm && r.arm?.gripper) m.set(arm.id, r.arm.gripper);
  });
  return m;
}

function words(g) {
  if (!g) return '—';
  const link = g.link && !g.link.up ? ' · link down' : '';
  const told = g.reported ? '' : ' (not reported: as commanded)';
  return `${g.state}${told}${link}`;
}

/** The deck's gripper buttons: one per targeted gripper, labelled with what a press does. */
export class GripperButtons {
  /** @param {(msg:object)=>void} send */
  constructor(send) {
    this.send = send;
    this.el = el('div', { class: 'pair gripper-buttons', id: 'gripper-buttons' });
    this.key = '';
  }

  update(state, system) {
    const byArm = gripperMap(state, system);
    const arms = targetedGrippers(state, system);
    const key = arms.map((id) => `${id}:${isClosed(byArm.get(id))}:${byArm.get(id)?.state}`).join();
    if (key === this.key) return;
    this.key = key;
    this.el.replaceChildren(...arms.map((arm) => {
      const g = byArm.get(arm);
      const close = !isClosed(g);
      const unit = arm.replace(/\.arm$/, '');
      return el('button', {
        type: 'button', class: 'btn btn-gripper', 'data-control': 'gripper', 'data-arm': arm,
        'data-state': g?.state ?? 'unknown',
        title: `${close ? 'Close' : 'Open'} the gripper of ${arm} (now ${words(g)}) · R3 · C toggles`,
        on: { click: () => this.send({ type: 'gripper', arm, close }) },
      }, `${close ? 'Grip' : 'Release'} ${unit}`);
    }));
  }
}

/** The side panel's gripper lines (hidden when no arm has a gripper). */
export class GripperPanel {
  constructor() {
    this.list = el('div', { id: 'grippers' });
    this.el = el('section', { class: 'st-section grippers-section', hidden: true },
      el('h3', { text: 'Grippers' }), this.list);
    this.rows = new Map();
  }

  setSystem(system) {
    this.rows.clear();
    const arms = (system?.units ?? []).filter((u) => u.arm?.gripper).map((u) => u.arm.id);
    this.list.replaceChildren(...arms.map((id) => {
      const value = el('span', { class: 'gripper-state', dataset: { arm: id } });
      this.rows.set(id, value);
      return el('div', { class: 'st-row' }, el('span', { text: id }), value);
    }));
    this.el.hidden = arms.length === 0;
  }

  update(state, system) {
    for (const [id, g] of gripperMap(state, system)) {
      const row = this.rows.get(id);
      if (!row) continue;
      setText(row, `${words(g)}${g.holds ? ' · holds' : ''}`);
      row.dataset.state = g.state;
    }
  }
}

/** Jaw gap drawn per state, metres. */
const GAP = { open: 0.09, opening: 0.05, closing: 0.05, closed: 0.02, unknown: 0.05 };

/** Two jaws on an end effector, opened or closed as its gripper reports. */
export class Jaws {
  /** @param {typeof import('three')} THREE */
  constructor(THREE) {
    this.group = new THREE.Group();
    const mat = new THREE.MeshStandardMaterial({ color: 0xd6dde8, roughness: 0.4, metalness: 0.4 });
    this.jaws = [0, 1].map(() => new THREE.Mesh(new THREE.BoxGeometry(0.07, 0.012, 0.03), mat));
    this.group.add(...this.jaws);
    this.group.visible = false;
    this.gap = null;
    this.state = null;
  }

  /** Places the jaws at the EE (`pose`: world pose; tool forward = +x) with its gripper `g`. */
  update(pose, g, applyPose) {
    this.group.visible = Boolean(pose && g);
    if (!this.group.visible) return;
    applyPose(this.group, pose);
    this.state = g.state;
    this.gap = GAP[g.state] ?? GAP.unknown;
    this.jaws[0].position.set(0.055, this.gap / 2, 0);
    this.jaws[1].position.set(0.055, -this.gap / 2, 0);
  }
}
