// world.js — what the 3D view shows, rebuilt from `hello.system` and moved by every `state`:
// bases as boxes sized from the config with a heading arrow, arms as links mount → shoulder →
// elbow → end effector, EE actual and target (ghost), the object sphere (diameter, centre,
// axes, grasp points; a dashed preview while not held), followers' formation targets as ghost
// boxes, reach shells, and a label per unit. Parts the current mode targets are cyan and tagged;
// picked-but-not-applied parts violet; untracked and disconnected parts red and tagged.

import * as THREE from 'three';
import { Jaws } from './grippers.js';
import { axesTriad, linkMesh, setLink } from './view.js';
import { el, limitMargin, num, setText, splitPart } from './ui.js';
import { traitsOf } from './rules.js';
import { limitName } from './verdict.js';

export const COLOURS = {
  base: 0x344056, baseEdge: 0x7f8ea8, arm: 0x9aa7bf,
  target: 0x22d3ee, pending: 0xc084fc, grasp: 0xfacc15, object: 0xff8a3d,
  limit: 0xff4d5e, down: 0x5a2630, ghost: 0x9fe8ff,
};

function poseMatrix(pose, out = new THREE.Matrix4()) {
  const [x, y, z] = pose.p;
  const [qx, qy, qz, qw] = pose.q;
  return out.compose(new THREE.Vector3(x, y, z), new THREE.Quaternion(qx, qy, qz, qw), new THREE.Vector3(1, 1, 1));
}

/** A two-point line (dashed if the material is) whose ends move in place, never reallocated. */
function segment(material) {
  const geo = new THREE.BufferGeometry();
  geo.setAttribute('position', new THREE.Float32BufferAttribute(new Float32Array(6), 3));
  geo.setAttribute('lineDistance', new THREE.Float32BufferAttribute(new Float32Array(2), 1));
  const line = new THREE.Line(geo, material);
  line.frustumCulled = false;
  return line;
}

function setSegment(line, a, b) {
  const pos = line.geometry.getAttribute('position');
  pos.setXYZ(0, a.x, a.y, a.z);
  pos.setXYZ(1, b.x, b.y, b.z);
  pos.needsUpdate = true;
  const dist = line.geometry.getAttribute('lineDistance');
  dist.setX(1, a.distanceTo(b));
  dist.needsUpdate = true;
}

function applyPose(obj, pose) {
  obj.position.set(pose.p[0], pose.p[1], pose.p[2]);
  obj.quaternion.set(pose.q[0], pose.q[1], pose.q[2], pose.q[3]);
}

/** A spherical shell band about the origin, cut to heights [hMin, hMax], axis +z. */
function shellGeometry(radius, hMin, hMax) {
  const c = (v) => Math.max(-1, Math.min(1, v / radius));
  const t0 = Math.acos(c(hMax));
  const t1 = Math.acos(c(hMin));
  const geo = new THREE.SphereGeometry(radius, 28, 14, 0, Math.PI * 2, t0, Math.max(0.01, t1 - t0));
  geo.rotateX(Math.PI / 2); // three's +y pole → +z
  return geo;
}

function reachShell(reach) {
  const g = new THREE.Group();
  const [sx, sy, sz] = reach.shoulder;
  const hMin = reach.z_min - sz;
  const hMax = reach.z_max - sz;
  const fill = new THREE.MeshBasicMaterial({ color: COLOURS.target, transparent: true, opacity: 0.03, side: THREE.DoubleSide, depthWrite: false });
  const wire = new THREE.MeshBasicMaterial({ color: COLOURS.target, transparent: true, opacity: 0.13, wireframe: true, depthWrite: false });
  for (const r of [reach.max_radius, reach.min_radius]) {
    if (!(r > 0)) continue;
    const geo = shellGeometry(r, hMin, hMax);
    const a = new THREE.Mesh(geo, fill);
    const b = new THREE.Mesh(geo, wire);
    a.position.set(sx, sy, sz);
    b.position.set(sx, sy, sz);
    g.add(a, b);
  }
  g.userData.materials = [fill, wire];
  g.visible = false;
  return g;
}

function headingArrow(l, w, colour) {
  const s = Math.min(l, w) * 0.42;
  const shape = new THREE.Shape();
  shape.moveTo(s * 0.9, 0);
  shape.lineTo(-s * 0.5, s * 0.55);
  shape.lineTo(-s * 0.25, 0);
  shape.lineTo(-s * 0.5, -s * 0.55);
  shape.closePath();
  const mesh = new THREE.Mesh(new THREE.ShapeGeometry(shape), new THREE.MeshBasicMaterial({ color: colour }));
  mesh.position.x = l * 0.12;
  return mesh;
}

export class World {
  /** @param {import('./view.js').View} view */
  constructor(view) {
    this.view = view;
    this.root = new THREE.Group();
    view.scene.add(this.root);
    this.units = new Map();
    this.fitted = false;
  }

  setSystem(system) {
    this.root.clear();
    this.view.clearLabels();
    this.view.pickables = [];
    this.units.clear();
    this.fitted = false;
    this.system = system;
    for (const cfg of system.units) this.units.set(cfg.id, this.buildUnit(cfg));
    this.buildObject();
    this.view.requestRender();
  }

  /** A unit's drawing: its base and arm (whichever it has) and its label. */
  buildUnit(cfg) {
    const u = { id: cfg.id, cfg, base: null, arm: null };
    if (cfg.base) u.base = this.buildBase(cfg);
    if (cfg.arm) u.arm = this.buildArm(cfg);
    this.buildLabel(u);
    return u;
  }

  /** Registers `mesh` for click picking as `part` of `unit`. */
  pickable(mesh, unit, part) {
    mesh.userData.pick = { unit, part };
    this.view.pickables.push(mesh);
    return mesh;
  }

  /** A base: a box sized from the config with a heading arrow and bumper (legs if legged), and its formation ghost. */
  buildBase(cfg) {
    const [l, w, h] = cfg.base.size;
    const root = new THREE.Group();
    const bodyMat = new THREE.MeshStandardMaterial({ color: COLOURS.base, roughness: 0.7, metalness: 0.1, transparent: true, opacity: 0.95 });
    // A legged base's body stands on its legs: the body is the upper part of its height.
    const legged = cfg.base.kind === 'legged';
    const bodyH = legged ? h * 0.45 : h;
    const bodyZ = h - bodyH / 2;
    const geo = new THREE.BoxGeometry(l, w, bodyH);
    const body = this.pickable(new THREE.Mesh(geo, bodyMat), cfg.id, 'base');
    body.position.z = bodyZ;
    const edgeMat = new THREE.LineBasicMaterial({ color: COLOURS.baseEdge });
    const edges = new THREE.LineSegments(new THREE.EdgesGeometry(geo), edgeMat);
    edges.position.z = bodyZ;
    const arrow = headingArrow(l, w, 0xe6ebf5);
    arrow.position.z = h + 0.003;
    const bumper = new THREE.Mesh(new THREE.BoxGeometry(0.025, w * 0.9, bodyH * 0.5), new THREE.MeshBasicMaterial({ color: 0xe6ebf5 }));
    bumper.position.set(l / 2 + 0.012, 0, bodyZ);
    root.add(body, edges, arrow, bumper);
    if (legged) {
      // Four legs outside the body, hip → knee (bent back) → foot, from the body to the floor.
      const legMat = new THREE.MeshStandardMaterial({ color: 0x9aa7bf, roughness: 0.5 });
      const footMat = new THREE.MeshStandardMaterial({ color: 0x2b3447 });
      const hipZ = h - bodyH * 0.8;
      for (const sx of [-1, 1]) for (const sy of [-1, 1]) {
        const y = sy * (w / 2 + 0.03);
        const hip = new THREE.Vector3(sx * l * 0.36, y, hipZ);
        const knee = new THREE.Vector3(sx * l * 0.36 - 0.05, y, hipZ * 0.5);
        const foot = new THREE.Vector3(sx * l * 0.36, y, 0.02);
        const thigh = this.pickable(linkMesh(0.022, legMat), cfg.id, 'base');
        const shin = this.pickable(linkMesh(0.016, legMat), cfg.id, 'base');
        setLink(thigh, hip, knee);
        setLink(shin, knee, foot);
        const paw = new THREE.Mesh(new THREE.SphereGeometry(0.024, 10, 8), footMat);
        paw.position.copy(foot);
        root.add(thigh, shin, paw);
      }
    }
    const { ghostRoot, tether } = this.buildFormationGhost(geo, l, w, h);
    this.root.add(root, ghostRoot, tether);
    return { root, body, bodyMat, edgeMat, ghostRoot, tether, size: cfg.base.size, matrix: new THREE.Matrix4(), known: false };
  }

  /** A follower's formation target: the base's outline dashed, a faint arrow, and a tether to it. */
  buildFormationGhost(geo, l, w, h) {
    const ghostMat = new THREE.LineDashedMaterial({ color: COLOURS.ghost, dashSize: 0.06, gapSize: 0.04, transparent: true, opacity: 0.85 });
    const ghost = new THREE.LineSegments(new THREE.EdgesGeometry(geo), ghostMat);
    ghost.computeLineDistances();
    const ghostRoot = new THREE.Group();
    ghost.position.z = h / 2;
    const ghostArrow = headingArrow(l, w, COLOURS.ghost);
    ghostArrow.material.transparent = true;
    ghostArrow.material.opacity = 0.5;
    ghostArrow.position.z = h + 0.003;
    ghostRoot.add(ghost, ghostArrow);
    ghostRoot.visible = false;
    const tether = segment(new THREE.LineDashedMaterial({ color: COLOURS.ghost, dashSize: 0.05, gapSize: 0.05 }));
    tether.visible = false;
    return { ghostRoot, tether };
  }

  /** An arm: links, joints, mount disc (and pedestal when fixed), the EE with axes, its target ghost, and its reach shell. */
  buildArm(cfg) {
    const a = cfg.arm;
    const pick = (m) => this.pickable(m, cfg.id, 'arm');
    const mat = new THREE.MeshStandardMaterial({ color: COLOURS.arm, roughness: 0.45, metalness: 0.3 });
    const g = new THREE.Group();
    const links = [linkMesh(0.04, mat), linkMesh(0.032, mat), linkMesh(0.026, mat)].map(pick);
    const joints = [0.055, 0.045].map((r) => pick(new THREE.Mesh(new THREE.SphereGeometry(r, 16, 12), mat)));
    const mountDisc = pick(new THREE.Mesh(new THREE.CylinderGeometry(0.07, 0.07, 0.025, 20), mat));
    mountDisc.rotation.x = Math.PI / 2;
    const ee = pick(new THREE.Mesh(new THREE.SphereGeometry(0.035, 16, 12), new THREE.MeshStandardMaterial({ color: 0xffffff, emissive: 0x333333 })));
    const eeAxes = axesTriad(0.13, 0.006);
    const targetMat = new THREE.MeshBasicMaterial({ color: COLOURS.ghost, wireframe: true, transparent: true, opacity: 0.7 });
    const target = new THREE.Mesh(new THREE.SphereGeometry(0.05, 12, 8), targetMat);
    const targetAxes = axesTriad(0.1, 0.004, 0.45);
    const tether = segment(new THREE.LineDashedMaterial({ color: COLOURS.ghost, dashSize: 0.02, gapSize: 0.015 }));
    const jaws = new Jaws(THREE);
    g.add(...links, ...joints, mountDisc, ee, eeAxes, target, targetAxes, tether, jaws.group);
    let pedestal = null;
    if (a.mount.world_from_mount) {
      pedestal = pick(new THREE.Mesh(new THREE.CylinderGeometry(0.09, 0.12, 1, 20), new THREE.MeshStandardMaterial({ color: 0x2b3447, roughness: 0.8 })));
      g.add(pedestal);
    }
    const shell = reachShell(a.reach);
    this.root.add(g, shell);
    const local = a.mount.base_from_mount ?? a.mount.world_from_mount;
    return {
      g, mat, links, joints, mountDisc, ee, eeAxes, target, targetMat, targetAxes, tether, pedestal, shell, jaws,
      fixed: Boolean(a.mount.world_from_mount), mountLocal: poseMatrix(local), reach: a.reach,
      mount: new THREE.Matrix4(), eePos: null,
    };
  }

  /** The unit's HTML label (name and tags), anchored above it. */
  buildLabel(u) {
    u.labelName = el('b', { text: u.id });
    u.labelTags = el('span', { class: 'tags' });
    u.label = el('div', { class: 'label3d', dataset: { unit: u.id } }, u.labelName, u.labelTags);
    u.anchor = new THREE.Vector3();
    u.anchorOk = false;
    u.rank = 0;
    this.view.addLabel(u.label, () => (u.anchorOk ? u.anchor : null), () => u.rank);
  }
  buildObject() {
    const g = new THREE.Group();
    const mat = new THREE.MeshStandardMaterial({ color: COLOURS.object, transparent: true, opacity: 0.32, roughness: 0.3, depthWrite: false });
    const sphere = new THREE.Mesh(new THREE.SphereGeometry(1, 40, 24), mat);
    const wireMat = new THREE.MeshBasicMaterial({ color: COLOURS.object, wireframe: true, transparent: true, opacity: 0.35 });
    const wire = new THREE.Mesh(new THREE.SphereGeometry(1, 16, 10), wireMat);
    const ball = new THREE.Group();
    ball.add(sphere, wire);
    const centre = new THREE.Mesh(new THREE.SphereGeometry(0.018, 12, 8), new THREE.MeshBasicMaterial({ color: 0xffffff }));
    const axes = new THREE.Group();
    g.add(ball, centre, axes);
    this.root.add(g);
    const graspMat = new THREE.MeshStandardMaterial({ color: COLOURS.grasp, emissive: 0x6b5200 });
    const graspLineMat = new THREE.LineBasicMaterial({ color: COLOURS.grasp, transparent: true, opacity: 0.8 });
    const graspGroup = new THREE.Group();
    const graspGeo = new THREE.SphereGeometry(0.028, 14, 10);
    const graspPool = new Map();
    for (const u of this.system.units) {
      if (!u.arm) continue;
      const dot = new THREE.Mesh(graspGeo, graspMat);
      const line = segment(graspLineMat);
      graspGroup.add(dot, line);
      graspPool.set(u.arm.id, { dot, line });
    }
    this.root.add(graspGroup);
    const label = el('div', { class: 'label3d label-object' });
    this.object = { g, ball, mat, wireMat, axes, axesFor: 0, graspGroup, graspPool, label, anchor: new THREE.Vector3(), shown: false };
    this.view.addLabel(label, () => (this.object.shown ? this.object.anchor : null), () => (this.object.held ? 1.5 : 0.5));
    g.visible = false;
  }

  /**
   * @param {object} s the `state` message
   * @param {object} ui { pending: string[] (part ids), showReach, showLabels, close: pairs of
   *   bases too close (proximity.js) }
   * @returns {THREE.Vector3|null} the centre of the targeted parts (for follow mode)
   */
  /** The jaws drawn on arm `armId`'s end effector: shown, their gap (m) and the state drawn. */
  jaws(armId) {
    for (const u of this.units?.values?.() ?? []) {
      if (u.cfg?.arm?.id === armId && u.arm) {
        const j = u.arm.jaws;
        return { visible: j.group.visible, gap: j.gap, state: j.state };
      }
    }
    return null;
  }

  update(s, ui) {
    if (!this.system) return null;
    const mode = s.mode;
    const traits = traitsOf(mode.group);
    const limiting = new Map();
    for (const l of s.safety.limits ?? []) if (!limiting.has(l.part)) limiting.set(l.part, l);
    const grasp = new Set(mode.grasp ?? []);
    const ctx = {
      mode, traits, limiting, ui,
      targets: new Set(mode.targets),
      grasp,
      picked: ui.pending ?? [],
      robots: new Map(s.robots.map((r) => [r.id, r])),
      involvedArms: this.involvedArms(mode, traits, grasp),
      close: new Set((ui.close ?? []).flatMap((c) => [c.a, c.b])),
      box: new THREE.Box3(),
    };
    for (const u of this.units.values()) {
      const r = ctx.robots.get(u.id);
      const tags = [];
      u.anchorOk = false;
      const baseMatrix = u.base ? this.updateBase(u, r?.base, ctx, tags) : null;
      if (u.arm) this.updateArm(u, r?.arm, baseMatrix, ctx, tags);
      this.showTags(u, tags, ui.showLabels);
    }
    this.updateObject(s.object, ctx.robots, ui.showLabels);
    this.showProximity(ui.close ?? []);
    this.fitOnce(ctx.box);
    this.lastBox = ctx.box;
    this.view.requestRender();
    return this.targetCentre(mode, ctx.robots);
  }

  /** A red line between the closest points of each pair of bases that are too close. */
  showProximity(close) {
    this.closeLines ??= [];
    while (this.closeLines.length < close.length) {
      const line = segment(new THREE.LineBasicMaterial({ color: COLOURS.limit }));
      this.root.add(line);
      this.closeLines.push(line);
    }
    this.closeLines.forEach((line, i) => {
      const c = close[i];
      line.visible = Boolean(c);
      if (c) setSegment(line, new THREE.Vector3(c.p[0], c.p[1], 0.02), new THREE.Vector3(c.q[0], c.q[1], 0.02));
    });
  }

  /** The mean position of the targeted parts: a base's pose, an arm's EE (else its mount). */
  targetCentre(mode, robots) {
    const pts = [];
    for (const t of mode.targets) {
      const { unit, part } = splitPart(t);
      const r = robots.get(unit);
      const u = this.units.get(unit);
      if (part === 'base' && r?.base?.pose) pts.push(r.base.pose.p);
      else if (part === 'arm' && r?.arm?.ee) pts.push(r.arm.ee.p);
      else if (part === 'arm' && u?.arm) pts.push(new THREE.Vector3().setFromMatrixPosition(u.arm.mount).toArray());
    }
    if (!pts.length) return null;
    const c = new THREE.Vector3();
    for (const p of pts) c.add(new THREE.Vector3(...p));
    return c.divideScalar(pts.length);
  }

  /** How the mode sees part `id`: targeted, picked (its place in the pending set, or −1), limited. */
  role(id, ctx) {
    return { isTarget: ctx.targets.has(id), pendingIdx: ctx.picked.indexOf(id), limited: ctx.limiting.get(id) };
  }

  /** A base: placed, coloured and tagged by its role, with its formation ghost; returns its world matrix (null: no pose yet). */
  updateBase(u, b, ctx, tags) {
    const role = this.role(u.cfg.base.id, ctx);
    const baseMatrix = this.placeBase(u, b, ctx.box);
    const untracked = b && !b.tracked;
    const down = b && b.link && !b.link.up;
    this.paintBase(u.base, role, untracked, down);
    tags.push(...this.baseTags(u.cfg.base.id, role, ctx, untracked, down));
    this.showFormationTarget(u.base, b, Boolean(baseMatrix));
    return baseMatrix;
  }

  /** Moves the base to its pose, grows the view's bounds and anchors the label above it. */
  placeBase(u, b, box) {
    const known = Boolean(b?.pose);
    u.base.root.visible = known;
    if (!known) return null;
    applyPose(u.base.root, b.pose);
    u.base.root.updateMatrixWorld();
    const baseMatrix = u.base.root.matrixWorld;
    const [l, w, h] = u.base.size;
    for (const [sx, sy] of [[1, 1], [1, -1], [-1, 1], [-1, -1]]) {
      for (const z of [0, h]) box.expandByPoint(new THREE.Vector3(sx * l / 2, sy * w / 2, z).applyMatrix4(baseMatrix));
    }
    // The label sits at the base's foot (drawn just below this point), not up at the gripper.
    u.anchor.set(b.pose.p[0], b.pose.p[1], 0);
    u.anchorOk = true;
    return baseMatrix;
  }

  /** Body and edge colours: targeted cyan, picked violet, link down or untracked or limited red. */
  paintBase(B, { isTarget, pendingIdx, limited }, untracked, down) {
    let colour = COLOURS.base;
    let edge = COLOURS.baseEdge;
    if (isTarget) { colour = 0x0e5563; edge = COLOURS.target; }
    if (pendingIdx >= 0) { colour = 0x3b2a5c; edge = COLOURS.pending; }
    if (down) { colour = COLOURS.down; edge = COLOURS.limit; }
    if (untracked) edge = COLOURS.limit;
    if (limited) edge = COLOURS.limit;
    B.bodyMat.color.setHex(colour);
    B.bodyMat.opacity = untracked ? 0.35 : 0.95;
    B.edgeMat.color.setHex(edge);
  }

  /** A base's tags: BASE, or LEADER / FOLLOWER where the group has a leader; its pick; its troubles. */
  baseTags(partId, { isTarget, pendingIdx, limited }, ctx, untracked, down) {
    const { mode, traits } = ctx;
    const tags = [];
    if (isTarget) {
      if (traits.leader) tags.push([mode.leader === partId ? 'LEADER' : 'FOLLOWER', 'target']);
      else tags.push(['BASE', 'target']);
    }
    if (pendingIdx >= 0) tags.push([traits.leader && pendingIdx === 0 ? 'PICK 1 · LEADS' : `PICK ${pendingIdx + 1}`, 'pending']);
    if (untracked) tags.push(['UNTRACKED', 'danger']);
    if (down) tags.push(['BASE LINK DOWN', 'danger']);
    if (limited) tags.push([`LIMIT ${limitName(limited.kind)}`, 'danger']);
    if (ctx.close.has(partId)) tags.push(['TOO CLOSE', 'danger']);
    return tags;
  }

  /** A follower's formation pose as a ghost box, tethered to the base when its pose is known. */
  showFormationTarget(B, b, known) {
    const ft = b?.formation_target;
    B.ghostRoot.visible = Boolean(ft);
    B.tether.visible = Boolean(ft && known);
    if (!ft) return;
    applyPose(B.ghostRoot, ft);
    if (known) setSegment(B.tether, new THREE.Vector3(...b.pose.p), new THREE.Vector3(...ft.p));
  }

  /** An arm: links from its mount, its EE and target, coloured and tagged by its role, and its reach shell. */
  updateArm(u, a, baseMatrix, ctx, tags) {
    const A = u.arm;
    const partId = u.cfg.arm.id;
    const role = this.role(partId, ctx);
    const mountOk = this.placeMount(A, baseMatrix);
    const eePos = a?.ee ? new THREE.Vector3(...a.ee.p) : null;
    A.g.visible = mountOk || Boolean(eePos);
    if (mountOk) this.drawLinks(u, eePos, ctx.box);
    this.showEeAndTarget(A, a, eePos, ctx.box);
    A.jaws.update(eePos ? a.ee : null, a?.gripper ?? null, applyPose);
    const down = a && a.link && !a.link.up;
    const grasping = ctx.traits.cooperative && ctx.grasp.has(partId);
    this.paintArm(A, role, grasping, down);
    tags.push(...this.armTags(role, grasping, down));
    const reachLimited = role.limited?.kind === 'reach';
    this.showShell(A, mountOk && ((ctx.ui.showReach && ctx.involvedArms.has(partId)) || reachLimited), reachLimited);
    A.eePos = eePos;
  }

  /** The arm's mount frame: fixed in the world, or on its base (false: the base has no pose yet). */
  placeMount(A, baseMatrix) {
    let mountOk = true;
    if (A.fixed) A.mount.copy(A.mountLocal);
    else if (baseMatrix) A.mount.multiplyMatrices(baseMatrix, A.mountLocal);
    else mountOk = false;
    for (const m of [...A.links, ...A.joints, A.mountDisc]) m.visible = mountOk;
    if (A.pedestal) {
      const mountPos = new THREE.Vector3().setFromMatrixPosition(A.mount);
      setLink(A.pedestal, new THREE.Vector3(mountPos.x, mountPos.y, 0), mountPos);
      A.pedestal.scale.x = A.pedestal.scale.z = 1;
    }
    return mountOk;
  }

  /** Mount disc and links mount → shoulder → elbow → EE; anchors the label of a fixed arm (or of a unit whose base has no pose). */
  drawLinks(u, eePos, box) {
    const A = u.arm;
    const mountPos = new THREE.Vector3().setFromMatrixPosition(A.mount);
    const shoulder = new THREE.Vector3(...A.reach.shoulder).applyMatrix4(A.mount);
    A.mountDisc.position.copy(mountPos);
    A.mountDisc.quaternion.setFromRotationMatrix(A.mount).multiply(new THREE.Quaternion().setFromAxisAngle(new THREE.Vector3(1, 0, 0), Math.PI / 2));
    setLink(A.links[0], mountPos, shoulder);
    A.joints[0].position.copy(shoulder);
    const end = eePos ?? shoulder.clone().add(new THREE.Vector3(0, 0, 0.2));
    const elbow = this.elbow(shoulder, end, A.reach.max_radius / 2, A.mount);
    A.joints[1].position.copy(elbow);
    setLink(A.links[1], shoulder, elbow);
    setLink(A.links[2], elbow, end);
    box.expandByPoint(mountPos);
    box.expandByPoint(shoulder);
    box.expandByPoint(elbow);
    // The pedestal's foot, where a fixed arm's label sits.
    box.expandByPoint(new THREE.Vector3(mountPos.x, mountPos.y, 0));
    if (A.fixed || !u.anchorOk) {
      u.anchor.set(mountPos.x, mountPos.y, 0);
      u.anchorOk = true;
    }
  }

  /** The measured EE with its axes, and its target as a ghost tethered to it. */
  showEeAndTarget(A, a, eePos, box) {
    const eeOk = Boolean(eePos);
    A.ee.visible = eeOk;
    A.eeAxes.visible = eeOk;
    if (eeOk) {
      applyPose(A.ee, a.ee);
      applyPose(A.eeAxes, a.ee);
      box.expandByPoint(eePos);
    }
    const tOk = Boolean(a?.target);
    A.target.visible = tOk;
    A.targetAxes.visible = tOk;
    A.tether.visible = tOk && eeOk;
    if (!tOk) return;
    applyPose(A.target, a.target);
    applyPose(A.targetAxes, a.target);
    if (eeOk) setSegment(A.tether, eePos, new THREE.Vector3(...a.target.p));
  }

  /** Arm colour: grasping gold, targeted cyan, picked violet, limited red, link down dark red. */
  paintArm(A, { isTarget, pendingIdx, limited }, grasping, down) {
    let colour = COLOURS.arm;
    if (grasping) colour = 0xd9b45a;
    if (isTarget) colour = COLOURS.target;
    if (pendingIdx >= 0) colour = COLOURS.pending;
    if (limited) colour = COLOURS.limit;
    if (down) colour = COLOURS.down;
    A.mat.color.setHex(colour);
    A.mat.emissive.setHex(isTarget || pendingIdx >= 0 ? 0x0a3440 : 0x000000);
    A.targetMat.color.setHex(isTarget ? COLOURS.target : COLOURS.ghost);
  }

  /** An arm's tags: ARM or GRASP, its pick, its troubles (a limit with its margin). */
  armTags({ isTarget, pendingIdx, limited }, grasping, down) {
    const tags = [];
    if (isTarget) tags.push(['ARM', 'target']);
    else if (grasping) tags.push(['GRASP', 'grasp']);
    if (pendingIdx >= 0) tags.push([`PICK ${pendingIdx + 1}`, 'pending']);
    if (down) tags.push(['ARM LINK DOWN', 'danger']);
    if (limited) tags.push([`LIMIT ${limitName(limited.kind)} ${limitMargin(limited)}`, 'danger']);
    return tags;
  }

  /** The reach shell at the mount, red when reach is the limit acting, else cyan. */
  showShell(A, show, reachLimited) {
    A.shell.visible = show;
    if (!show) return;
    A.shell.position.setFromMatrixPosition(A.mount);
    A.shell.quaternion.setFromRotationMatrix(A.mount);
    const c = reachLimited ? COLOURS.limit : COLOURS.target;
    for (const m of A.shell.userData.materials) m.color.setHex(c);
  }

  /**
   * On the first non-empty bounds: sizes the floor, and frames every robot — or puts the
   * camera where `savedCamera` (this system's remembered camera) says.
   */
  fitOnce(box) {
    if (this.fitted || box.isEmpty()) return;
    this.fitted = true;
    this.bounds = box.clone();
    const extent = Math.max(Math.abs(box.min.x), Math.abs(box.max.x), Math.abs(box.min.y), Math.abs(box.max.y));
    this.view.setFloor(Math.max(8, 2 * Math.ceil(extent + 2)));
    if (this.savedCamera) {
      this.view.setCameraState(this.savedCamera);
      this.view.userMoved = true;
    } else {
      this.view.fit(box);
    }
  }
  /**
   * Arms whose reach matters in this mode (reach shells "on request"): the targeted part's arm
   * (a targeted base carries its unit's arm), the targeted arms, or else the grasping arms.
   */
  involvedArms(mode, traits, grasp) {
    const out = new Set();
    if (traits.targets === 'part') {
      for (const t of mode.targets) {
        const { unit, part } = splitPart(t);
        const cfg = this.units.get(unit)?.cfg;
        if (part === 'arm') out.add(t);
        else if (cfg?.arm) out.add(cfg.arm.id);
      }
    } else if (traits.targets === 'arms') {
      for (const t of mode.targets) out.add(t);
    } else {
      for (const g of grasp) out.add(g);
    }
    return out;
  }

  /** A plausible elbow for a two-link drawing of the arm (links of length L, elbow up). */
  elbow(shoulder, ee, L, mount) {
    const d = new THREE.Vector3().subVectors(ee, shoulder);
    const len = d.length();
    const mid = shoulder.clone().addScaledVector(d, 0.5);
    if (len < 1e-6) return mid.add(new THREE.Vector3(0, 0, L));
    d.divideScalar(len);
    const up = new THREE.Vector3(0, 0, 1);
    const perp = up.clone().addScaledVector(d, -up.dot(d));
    if (perp.lengthSq() < 1e-6) perp.setFromMatrixColumn(mount, 0).addScaledVector(d, -perp.dot(d));
    perp.normalize();
    const h = len < 2 * L ? Math.sqrt(L * L - (len / 2) ** 2) : 0;
    return mid.addScaledVector(perp, h);
  }

  /** The label's tags, its highlight, and whether it shows at all. */
  showTags(u, tags, showLabels) {
    const key = tags.map((t) => t.join(':')).join('|');
    if (u.tagKey !== key) {
      u.tagKey = key;
      u.labelTags.replaceChildren(...tags.map(([text, kind]) => el('span', { class: `tag tag-${kind}`, text })));
    }
    const isTarget = tags.some((t) => t[1] === 'target');
    u.label.classList.toggle('is-target', isTarget);
    u.label.classList.toggle('is-pending', tags.some((t) => t[1] === 'pending'));
    u.label.classList.toggle('is-danger', tags.some((t) => t[1] === 'danger'));
    // With labels off, targeted and troubled units keep theirs: the mode must stay unmistakable.
    u.label.hidden = !showLabels && tags.length === 0;
    u.rank = tags.some((t) => t[1] === 'target' || t[1] === 'danger' || t[1] === 'pending') ? 2 : 0;
  }

  updateObject(o, robots, showLabels) {
    const O = this.object;
    const visible = Boolean(o && o.diameter > 0);
    O.g.visible = visible;
    O.graspGroup.visible = visible;
    O.shown = visible;
    if (!visible) { O.label.hidden = true; return; }
    O.label.hidden = false;
    const r = o.diameter / 2;
    O.g.position.set(...o.center);
    O.g.quaternion.set(...o.q);
    O.ball.scale.setScalar(r);
    O.mat.opacity = o.held ? 0.34 : 0.1;
    O.wireMat.opacity = o.held ? 0.35 : 0.5;
    O.wireMat.color.setHex(o.held ? COLOURS.object : 0x9aa7bf);
    if (Math.abs(O.axesFor - o.diameter) > 0.01 * o.diameter) {
      O.axes.clear();
      O.axes.add(axesTriad(r * 1.35, Math.max(0.004, r * 0.025)));
      O.axesFor = o.diameter;
    }
    // Grasp points: where the grasping arms' end effectors are.
    const centre = new THREE.Vector3(...o.center);
    const grasping = new Set(o.grasp ?? []);
    for (const [id, { dot, line }] of O.graspPool) {
      const ee = grasping.has(id) ? robots.get(splitPart(id).unit)?.arm?.ee : null;
      dot.visible = line.visible = Boolean(ee);
      if (!ee) continue;
      const p = new THREE.Vector3(...ee.p);
      dot.position.copy(p);
      setSegment(line, centre, p);
    }
    O.anchor.set(o.center[0], o.center[1], o.center[2] + r + 0.12);
    const strain = Number.isFinite(o.grasp_strain) ? ` · strain ${num(o.grasp_strain * 1000, 1)} mm` : '';
    setText(O.label, o.held ? `object ⌀ ${num(o.diameter, 3)} m${strain}` : `object preview ⌀ ${num(o.diameter, 3)} m (not held)`);
    O.label.classList.toggle('is-preview', !o.held);
    O.held = o.held;
    O.label.hidden = !showLabels && !o.held;
  }

  /** The current bounds of everything (for "fit"). */
  fitAll() {
    if (this.lastBox && !this.lastBox.isEmpty()) this.view.fit(this.lastBox);
  }
}
