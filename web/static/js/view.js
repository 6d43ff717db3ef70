// view.js — the three.js viewport, world z up: renderer, the orbit camera and the top-down
// (orthographic, +x up the screen) camera with their controls, floor grid and world axes, HTML
// labels projected onto the canvas, click picking by raycasting, and rendering on demand (a
// new state or a camera move), which keeps software-rendered big screens and headless tests cheap.

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

THREE.Object3D.DEFAULT_UP.set(0, 0, 1);

const BG = 0x0a0e16;

/** A cylinder of radius r between two points (a "link"); `setLink` moves it. */
export function linkMesh(r, material) {
  const geo = new THREE.CylinderGeometry(r, r, 1, 14, 1);
  return new THREE.Mesh(geo, material);
}

const Y = new THREE.Vector3(0, 1, 0);
const tmp = new THREE.Vector3();

export function setLink(mesh, a, b) {
  tmp.subVectors(b, a);
  const len = tmp.length();
  mesh.visible = len > 1e-5;
  if (!mesh.visible) return;
  mesh.position.copy(a).addScaledVector(tmp, 0.5);
  mesh.quaternion.setFromUnitVectors(Y, tmp.divideScalar(len));
  mesh.scale.set(1, len, 1);
}

/** Thick axes triad (x red, y green, z blue) of the given length. */
export function axesTriad(length, radius, opacity = 1) {
  const g = new THREE.Group();
  const colours = [0xff4d5e, 0x3ddc84, 0x4d8dff];
  const dirs = [new THREE.Vector3(1, 0, 0), new THREE.Vector3(0, 1, 0), new THREE.Vector3(0, 0, 1)];
  for (let i = 0; i < 3; i += 1) {
    const mat = new THREE.MeshBasicMaterial({ color: colours[i], transparent: opacity < 1, opacity, depthWrite: opacity >= 1 });
    const shaft = linkMesh(radius, mat);
    setLink(shaft, new THREE.Vector3(), dirs[i].clone().multiplyScalar(length * 0.8));
    const head = new THREE.Mesh(new THREE.ConeGeometry(radius * 2.6, length * 0.2, 12), mat);
    head.position.copy(dirs[i]).multiplyScalar(length * 0.9);
    head.quaternion.setFromUnitVectors(Y, dirs[i]);
    g.add(shaft, head);
  }
  return g;
}

export class View {
  /**
   * @param {HTMLElement} container
   * @param {object} o
   * @param {(hit:{unit:string, part:string}|null)=>void} o.onPick click on a pickable
   */
  constructor(container, { onPick }) {
    this.container = container;
    this.onPick = onPick;
    this.pickEnabled = false;
    this.buildRenderer(container);
    this.buildScene();
    this.buildCameras();
    this.floor = new THREE.Group();
    this.scene.add(this.floor);
    this.setFloor(10);
    this.labels = [];
    this.pickables = [];
    this.raycaster = new THREE.Raycaster();
    this.installPicking();
    this.dirty = true;
    this.frames = 0;
    this.followSize(container);
    this.startRendering();
  }

  /** The WebGL renderer and its canvas, with the label layer over it. */
  buildRenderer(container) {
    this.renderer = new THREE.WebGLRenderer({ antialias: true, powerPreference: 'high-performance' });
    this.basePixelRatio = Math.min(window.devicePixelRatio || 1, 2);
    this.renderer.setPixelRatio(this.basePixelRatio);
    this.renderer.setClearColor(BG, 1);
    this.canvas = this.renderer.domElement;
    this.canvas.id = 'view-canvas';
    this.labelLayer = document.createElement('div');
    this.labelLayer.className = 'labels';
    container.append(this.canvas, this.labelLayer);
  }

  /** The scene: background fog, sky light and a sun. */
  buildScene() {
    this.scene = new THREE.Scene();
    this.scene.fog = new THREE.Fog(BG, 18, 45);
    this.scene.add(new THREE.HemisphereLight(0xcfe0ff, 0x1a1f2b, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.8);
    sun.position.set(3, -4, 8);
    this.scene.add(sun);
  }

  /** The orbit (perspective) and top-down (orthographic, +x up the screen) cameras and their controls. */
  buildCameras() {
    this.persp = new THREE.PerspectiveCamera(45, 1, 0.05, 200);
    this.persp.position.set(-3.5, -4, 3);
    this.top = new THREE.OrthographicCamera(-5, 5, 5, -5, 0.1, 200);
    this.top.up.set(1, 0, 0); // +x (forward) points up the screen, +y to the left
    this.top.position.set(0, 0, 30);
    this.orbit = new OrbitControls(this.persp, this.canvas);
    this.orbit.enableDamping = false;
    this.orbit.maxPolarAngle = Math.PI * 0.495;
    this.topControls = new OrbitControls(this.top, this.canvas);
    this.topControls.enableRotate = false;
    this.topControls.screenSpacePanning = true;
    this.topControls.mouseButtons = { LEFT: THREE.MOUSE.PAN, MIDDLE: THREE.MOUSE.DOLLY, RIGHT: THREE.MOUSE.PAN };
    this.topControls.touches = { ONE: THREE.TOUCH.PAN, TWO: THREE.TOUCH.DOLLY_PAN };
    this.topControls.enabled = false;
    for (const c of [this.orbit, this.topControls]) {
      c.addEventListener('change', () => this.requestRender());
      // A camera the user moved is theirs: it is remembered, and no longer re-fitted on resize.
      c.addEventListener('end', () => { this.userMoved = true; this.onCameraMoved?.(); });
    }
    this.mode = 'orbit';
    this.camera = this.persp;
  }

  /** Keeps the canvas and both cameras sized to the container. */
  followSize(container) {
    this.resize = () => {
      const w = Math.max(1, container.clientWidth);
      const h = Math.max(1, container.clientHeight);
      this.renderer.setSize(w, h, false);
      this.canvas.style.width = `${w}px`;
      this.canvas.style.height = `${h}px`;
      this.persp.aspect = w / h;
      this.persp.updateProjectionMatrix();
      this.fitTopFrustum();
      this.requestRender();
      if (w !== this.size?.w || h !== this.size?.h) {
        this.size = { w, h };
        this.onResized?.();
      }
    };
    new ResizeObserver(this.resize).observe(container);
    this.resize();
  }

  /**
   * Renders on demand, at most ~40 fps, and trades resolution for frame rate when frames are
   * slow (software rendering): below ~11 fps the pixel ratio drops, above ~22 fps it recovers.
   */
  startRendering() {
    this.scale = 1;
    this.fps = 0;
    this.lastRender = 0;
    this.lastAdapt = 0;
    this.gapAvg = 0;
    const frame = (t) => {
      requestAnimationFrame(frame);
      if (!this.dirty || t - this.lastRender < 24) return;
      const gap = t - this.lastRender;
      this.lastRender = t;
      this.render();
      if (gap > 2000) return;
      this.gapAvg = this.gapAvg ? this.gapAvg * 0.85 + gap * 0.15 : gap;
      this.fps = 1000 / this.gapAvg;
      if (t - this.lastAdapt > 1000) this.adaptResolution(t);
    };
    requestAnimationFrame(frame);
  }

  /** Lowers the pixel ratio when frames come slowly, raises it again when they come fast. */
  adaptResolution(t) {
    const next = this.gapAvg > 90 ? Math.max(0.35, this.scale * 0.8) : this.gapAvg < 45 ? Math.min(1, this.scale * 1.15) : this.scale;
    if (Math.abs(next - this.scale) <= 1e-3) return;
    this.scale = next;
    this.lastAdapt = t;
    this.renderer.setPixelRatio(this.basePixelRatio * this.scale);
    this.resize();
  }

  /** Floor grid of `size` metres (1 m cells, 0.25 m minor lines) and the world axes. */
  setFloor(size) {
    this.floor.clear();
    const major = new THREE.GridHelper(size, size, 0x3a4a66, 0x26324a);
    major.rotation.x = Math.PI / 2;
    const minor = new THREE.GridHelper(size, size * 4, 0x161e2e, 0x161e2e);
    minor.rotation.x = Math.PI / 2;
    minor.position.z = -0.002;
    const ground = new THREE.Mesh(new THREE.PlaneGeometry(size, size),
      new THREE.MeshBasicMaterial({ color: 0x0d131f }));
    ground.position.z = -0.004;
    this.floor.add(ground, minor, major, axesTriad(0.6, 0.012));
    this.gridSize = size;
  }

  requestRender() { this.dirty = true; }

  /**
   * Adds an HTML label; `anchor()` returns its world position (or null to hide it) and
   * `priority()` its rank when labels crowd (higher first; 2 and up are never hidden).
   */
  addLabel(node, anchor, priority = () => 0) {
    this.labelLayer.append(node);
    const entry = { node, anchor, priority, shown: null, sizes: new Map() };
    this.labels.push(entry);
    return entry;
  }

  clearLabels() {
    for (const l of this.labels) l.node.remove();
    this.labels = [];
  }

  /** A label's size in px as it is drawn now (cached per text and class). */
  labelSize(l) {
    const key = `${l.node.className}|${l.node.textContent}`;
    let size = l.sizes.get(key);
    if (!size) {
      size = { w: l.node.offsetWidth, h: l.node.offsetHeight };
      if (l.sizes.size > 16) l.sizes.clear();
      l.sizes.set(key, size);
    }
    return size;
  }

  /**
   * Places the labels without overlap, with each other and with the view's toolbar, legend and
   * pick bar: each just below its anchor (a unit's is at its foot), else above, right or left of it; one that fits nowhere is collapsed to its name, and if
   * it still does not fit it is hidden — unless it ranks 2 or more (targeted, in trouble),
   * which is drawn anyway. Higher ranks are placed first.
   */
  placeLabels() {
    const w = this.canvas.clientWidth;
    const h = this.canvas.clientHeight;
    const v = new THREE.Vector3();
    const todo = [];
    for (const l of this.labels) {
      const p = l.node.hidden ? null : l.anchor();
      let at = null;
      if (p) {
        v.copy(p).project(this.camera);
        if (v.z > -1 && v.z < 1 && Math.abs(v.x) < 1.05 && Math.abs(v.y) < 1.05) at = { x: ((v.x + 1) / 2) * w, y: ((1 - v.y) / 2) * h };
      }
      if (at) todo.push({ l, at, rank: l.priority() });
      else this.showLabel(l, false);
    }
    todo.sort((a, b) => b.rank - a.rank);
    // The overlays on the view (toolbar, legend, pick bar) are taken already.
    const origin = this.canvas.getBoundingClientRect();
    const placed = [...this.container.querySelectorAll('.view-tools, .legend, .pending-bar')]
      .filter((n) => !n.hidden && n.offsetParent !== null)
      .map((n) => { const r = n.getBoundingClientRect(); return { x: r.left - origin.left, y: r.top - origin.top, w: r.width, h: r.height }; });
    const free = (r) => r.x >= 0 && r.y >= 0 && r.x + r.w <= w && r.y + r.h <= h
      && placed.every((q) => r.x + r.w + 3 <= q.x || q.x + q.w + 3 <= r.x || r.y + r.h + 2 <= q.y || q.y + q.h + 2 <= r.y);
    for (const { l, at, rank } of todo) {
      let spot = null;
      for (const collapsed of [false, true]) {
        l.node.classList.toggle('collapsed', collapsed);
        const { w: lw, h: lh } = this.labelSize(l);
        const options = [
          { x: at.x - lw / 2, y: at.y + 6 }, { x: at.x - lw / 2, y: at.y - lh - 6 },
          { x: at.x + 8, y: at.y - lh / 2 }, { x: at.x - lw - 8, y: at.y - lh / 2 },
        ].map((o) => ({ ...o, w: lw, h: lh }));
        spot = options.find(free) ?? null;
        if (spot) break;
        if (collapsed && rank >= 2) spot = options[0];
      }
      this.showLabel(l, Boolean(spot));
      if (!spot) continue;
      placed.push(spot);
      l.node.style.transform = `translate(${Math.round(spot.x)}px, ${Math.round(spot.y)}px)`;
    }
  }

  showLabel(l, show) {
    if (l.shown !== show) { l.node.style.visibility = show ? 'visible' : 'hidden'; l.shown = show; }
  }

  render() {
    this.dirty = false;
    this.renderer.render(this.scene, this.camera);
    this.placeLabels();
    this.frames += 1;
  }

  /** 'orbit' or 'top'. */
  setMode(mode) {
    this.mode = mode === 'top' ? 'top' : 'orbit';
    this.camera = this.mode === 'top' ? this.top : this.persp;
    this.orbit.enabled = this.mode === 'orbit';
    this.topControls.enabled = this.mode === 'top';
    this.requestRender();
  }

  fitTopFrustum() {
    const w = Math.max(1, this.container.clientWidth);
    const h = Math.max(1, this.container.clientHeight);
    const half = this.topHalf ?? 4;
    const aspect = w / h;
    this.top.left = -half * aspect;
    this.top.right = half * aspect;
    this.top.top = half;
    this.top.bottom = -half;
    this.top.updateProjectionMatrix();
  }

  /**
   * Frames a world box in both cameras: the orbit camera looks at its centre from the usual
   * direction, far enough for the box's bounding sphere to fit the narrower field of view;
   * the top view spans it with a margin.
   */
  fit(box) {
    if (box.isEmpty()) return;
    box = box.clone().expandByScalar(0.15);
    const centre = box.getCenter(new THREE.Vector3());
    const size = box.getSize(new THREE.Vector3());
    const radius = Math.max(0.6, 0.5 * size.length());
    const vfov = THREE.MathUtils.degToRad(this.persp.fov);
    const hfov = 2 * Math.atan(Math.tan(vfov / 2) * this.persp.aspect);
    // A little more than the sphere needs: the legend and the labels below the feet need room.
    const dist = (radius / Math.sin(Math.min(vfov, hfov) / 2)) * 1.08;
    const dir = new THREE.Vector3(-0.62, -0.55, 0.56).normalize();
    this.persp.position.copy(centre).addScaledVector(dir, dist);
    this.persp.far = Math.max(200, dist * 4);
    this.persp.updateProjectionMatrix();
    this.orbit.target.copy(centre);
    this.orbit.update();
    this.top.position.set(centre.x, centre.y, 30);
    this.topControls.target.set(centre.x, centre.y, 0);
    this.top.zoom = 1;
    const aspect = Math.max(1e-3, this.persp.aspect);
    // The top view has +x up the screen: its height spans x, its width y.
    this.topHalf = Math.max(size.x / 2, (size.y / 2) / aspect) + 0.3;
    this.fitTopFrustum();
    this.topControls.update();
    this.requestRender();
  }

  /** Where both cameras are (to be saved), as plain numbers. */
  cameraState() {
    return {
      position: this.persp.position.toArray(), target: this.orbit.target.toArray(),
      top: this.top.position.toArray(), topZoom: this.top.zoom, topHalf: this.topHalf ?? 4,
    };
  }

  /** Puts both cameras where `cameraState()` said. */
  setCameraState(c) {
    this.persp.position.fromArray(c.position);
    this.orbit.target.fromArray(c.target);
    this.orbit.update();
    this.top.position.fromArray(c.top);
    this.topControls.target.set(c.top[0], c.top[1], 0);
    this.top.zoom = c.topZoom;
    this.topHalf = c.topHalf;
    this.top.updateProjectionMatrix();
    this.fitTopFrustum();
    this.topControls.update();
    this.requestRender();
  }

  /** Moves both cameras (and what they look at) so that they centre on world point `p`. */
  centreOn(p) {
    const d = new THREE.Vector3(p.x - this.orbit.target.x, p.y - this.orbit.target.y, 0);
    if (d.lengthSq() < 1e-8) return;
    this.persp.position.add(d);
    this.orbit.target.add(d);
    this.orbit.update();
    this.top.position.x = p.x;
    this.top.position.y = p.y;
    this.topControls.target.set(p.x, p.y, 0);
    this.topControls.update();
    this.requestRender();
  }

  installPicking() {
    let down = null;
    this.canvas.addEventListener('pointerdown', (e) => { down = { x: e.clientX, y: e.clientY, t: performance.now(), id: e.pointerId }; });
    this.canvas.addEventListener('pointerup', (e) => {
      if (!down || down.id !== e.pointerId) return;
      const moved = Math.hypot(e.clientX - down.x, e.clientY - down.y);
      const quick = performance.now() - down.t < 600;
      down = null;
      if (moved < 6 && quick && this.pickEnabled) this.onPick(this.pick(e.clientX, e.clientY));
    });
    this.canvas.addEventListener('pointermove', (e) => {
      if (!this.pickEnabled || e.buttons) return;
      const hit = this.pick(e.clientX, e.clientY);
      this.canvas.style.cursor = hit ? 'pointer' : '';
    });
  }

  /** The pickable under a client point: `{unit, part}` or null. */
  pick(clientX, clientY) {
    const r = this.canvas.getBoundingClientRect();
    const ndc = new THREE.Vector2(((clientX - r.left) / r.width) * 2 - 1, -((clientY - r.top) / r.height) * 2 + 1);
    this.raycaster.setFromCamera(ndc, this.camera);
    const hits = this.raycaster.intersectObjects(this.pickables.filter((o) => o.visible), false);
    for (const h of hits) {
      let o = h.object;
      while (o && !o.userData.pick) o = o.parent;
      if (o) return o.userData.pick;
    }
    return null;
  }

  /** Screen position (client px) of a world point, for tests and tooltips. */
  toClient(p) {
    const v = new THREE.Vector3(...p).project(this.camera);
    const r = this.canvas.getBoundingClientRect();
    return { x: r.left + ((v.x + 1) / 2) * r.width, y: r.top + ((1 - v.y) / 2) * r.height };
  }

  /** Renders now and reads the frame back: brightness mean, variance and distinct colours. */
  samplePixels() {
    this.renderer.render(this.scene, this.camera);
    const gl = this.renderer.getContext();
    const w = gl.drawingBufferWidth;
    const h = gl.drawingBufferHeight;
    const px = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    let sum = 0;
    let sum2 = 0;
    const colours = new Set();
    const n = w * h;
    for (let i = 0; i < px.length; i += 4) {
      const l = 0.299 * px[i] + 0.587 * px[i + 1] + 0.114 * px[i + 2];
      sum += l;
      sum2 += l * l;
      if (colours.size < 5000 && (i & 0x3c) === 0) colours.add((px[i] << 16) | (px[i + 1] << 8) | px[i + 2]);
    }
    const mean = sum / n;
    return { width: w, height: h, mean, variance: sum2 / n - mean * mean, distinct: colours.size };
  }
}
