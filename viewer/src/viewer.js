// stride's motion viewer: draws the scene JSON of the page (src/view/scene.rs) with three.js.
// World frame z-up, metres, seconds. `window.strideViewer` exposes the state to tests and scripts.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const scene = JSON.parse(document.getElementById('stride-scene').textContent);
const body = scene.body;
const plan = scene.plan;
const duration = scene.duration;
const weight = scene.mass * 9.81;
// A body weight of force is drawn 1 m long.
const FORCE_SCALE = 1.0 / weight;
const EFFECTOR_COLORS = { left_foot: 0x1f77b4, right_foot: 0xd62728, left_hand: 0x2ca02c, right_hand: 0x9467bd };
const effectorColor = (e) => EFFECTOR_COLORS[e] ?? 0x8c564b;

// --- renderer, camera, lights ---
const stage = document.getElementById('stage');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
stage.prepend(renderer.domElement);
const world = new THREE.Scene();
world.background = new THREE.Color(0xf4f6f8);
const camera = new THREE.PerspectiveCamera(45, 1, 0.02, 200);
camera.up.set(0, 0, 1);
const controls = new OrbitControls(camera, renderer.domElement);
world.add(new THREE.HemisphereLight(0xffffff, 0x888877, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
sun.position.set(3, -4, 6);
world.add(sun);

// --- layers: each a group with a toggle ---
const layers = {};
function layer(name, label) {
  const g = new THREE.Group();
  world.add(g);
  layers[name] = g;
  const box = document.createElement('label');
  const input = document.createElement('input');
  input.type = 'checkbox';
  input.checked = true;
  input.dataset.layer = name;
  input.addEventListener('change', () => { g.visible = input.checked; render(); });
  box.append(input, ' ' + label);
  document.getElementById('layers').append(box);
  return g;
}

// --- the environment: floor, treads (from the foot patches), handrail (from the grasp points) ---
const allZ = scene.surfaces.flatMap((s) => s.vertices.map((v) => v[2]));
const floorZ = allZ.length ? Math.min(...allZ) : 0;
const env = layer('surfaces', 'surfaces');
{
  const floor = new THREE.Mesh(new THREE.PlaneGeometry(40, 40),
    new THREE.MeshLambertMaterial({ color: 0xdfe3e6 }));
  floor.position.z = floorZ - 0.001;
  env.add(floor);
  const grid = new THREE.GridHelper(40, 80, 0xb0b6bb, 0xc8cdd1);
  grid.rotation.x = Math.PI / 2;
  grid.position.z = floorZ;
  env.add(grid);
}
const patchMeshes = [];
{
  // Treads: the raised foot patches of one height make one block down to the floor.
  const treads = new Map();
  for (const s of scene.surfaces) {
    if (s.kind !== 'patch') continue;
    const z = s.vertices.reduce((a, v) => a + v[2], 0) / s.vertices.length;
    if (z - floorZ < 0.02 || Math.abs(s.normal[2]) < 0.9) continue;
    const key = Math.round(z * 100);
    const t = treads.get(key) ?? { z, lo: [Infinity, Infinity], hi: [-Infinity, -Infinity] };
    for (const v of s.vertices) {
      for (const j of [0, 1]) { t.lo[j] = Math.min(t.lo[j], v[j]); t.hi[j] = Math.max(t.hi[j], v[j]); }
    }
    treads.set(key, t);
  }
  const treadMat = new THREE.MeshLambertMaterial({ color: 0xc9b99a });
  const margin = 0.05;
  for (const t of treads.values()) {
    const sx = t.hi[0] - t.lo[0] + 2 * margin, sy = t.hi[1] - t.lo[1] + 2 * margin, sz = t.z - floorZ;
    const m = new THREE.Mesh(new THREE.BoxGeometry(sx, sy, sz), treadMat);
    m.position.set((t.lo[0] + t.hi[0]) / 2, (t.lo[1] + t.hi[1]) / 2, floorZ + sz / 2 - 0.002);
    env.add(m);
  }
  // Contact patches, lit while in contact.
  for (const s of scene.surfaces) {
    if (s.kind === 'patch') {
      const n = s.normal.map((x) => x * 0.002);
      const pos = [];
      for (let i = 1; i + 1 < s.vertices.length; i++) {
        for (const v of [s.vertices[0], s.vertices[i], s.vertices[i + 1]]) pos.push(v[0] + n[0], v[1] + n[1], v[2] + n[2]);
      }
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
      const mat = new THREE.MeshBasicMaterial({ color: effectorColor(s.effector), side: THREE.DoubleSide, transparent: true, opacity: 0.35 });
      const m = new THREE.Mesh(g, mat);
      env.add(m);
      patchMeshes.push({ surface: s, mesh: m });
    } else {
      const m = new THREE.Mesh(new THREE.SphereGeometry(0.025, 12, 8),
        new THREE.MeshBasicMaterial({ color: effectorColor(s.effector), transparent: true, opacity: 0.35 }));
      m.position.set(...s.vertices[0]);
      env.add(m);
      patchMeshes.push({ surface: s, mesh: m });
    }
  }
  // Handrail: a bar through each hand's grasp points (in the order they are used), 10 cm past the ends.
  const railMat = new THREE.MeshLambertMaterial({ color: 0x777777 });
  const byHand = new Map();
  for (const s of scene.surfaces) {
    if (s.kind !== 'point') continue;
    const list = byHand.get(s.effector) ?? [];
    list.push(s);
    byHand.set(s.effector, list);
  }
  for (const list of byHand.values()) {
    list.sort((a, b) => a.phases[0] - b.phases[0]);
    const pts = list.map((s) => new THREE.Vector3(...s.vertices[0]));
    if (pts.length === 1) pts.push(pts[0].clone().add(new THREE.Vector3(0.2, 0, 0)));
    const first = pts[0].clone().add(pts[0].clone().sub(pts[1]).setLength(0.1));
    const last = pts[pts.length - 1].clone().add(pts[pts.length - 1].clone().sub(pts[pts.length - 2]).setLength(0.1));
    const chain = [first, ...pts, last];
    for (let i = 0; i + 1 < chain.length; i++) {
      const a = chain[i], b = chain[i + 1], len = a.distanceTo(b);
      if (len < 1e-6) continue;
      const bar = new THREE.Mesh(new THREE.CylinderGeometry(0.015, 0.015, len, 12), railMat);
      bar.position.copy(a).add(b).multiplyScalar(0.5);
      bar.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), b.clone().sub(a).normalize());
      env.add(bar);
    }
  }
}

// --- the CoM: its path, the current CoM and its ground projection ---
const comLayer = layer('com', 'CoM');
{
  const g = new THREE.BufferGeometry().setFromPoints(plan.com.map((c) => new THREE.Vector3(...c)));
  comLayer.add(new THREE.Line(g, new THREE.LineBasicMaterial({ color: 0x000000 })));
}
const comBall = new THREE.Mesh(new THREE.SphereGeometry(0.035, 16, 12), new THREE.MeshLambertMaterial({ color: 0xff7f0e }));
const comShadow = new THREE.Mesh(new THREE.CircleGeometry(0.03, 20), new THREE.MeshBasicMaterial({ color: 0xff7f0e }));
const comDrop = new THREE.Line(new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(), new THREE.Vector3()]),
  new THREE.LineDashedMaterial({ color: 0xff7f0e, dashSize: 0.03, gapSize: 0.02 }));
comLayer.add(comBall, comShadow, comDrop);

// --- forces: one arrow per contact point (force formulation), or the total wrench at the CoM ---
const forceLayer = layer('forces', scene.control === 'forces' ? 'contact forces' : 'wrench at CoM');
const arrows = [];
function arrow(color) {
  const a = new THREE.ArrowHelper(new THREE.Vector3(0, 0, 1), new THREE.Vector3(), 0.1, color, 0.06, 0.035);
  forceLayer.add(a);
  arrows.push(a);
  return a;
}
const maxPoints = plan.point_forces.reduce((m, n) => Math.max(m, n.length), 0);
for (let i = 0; i < maxPoints; i++) arrow(0xe6550d);
const wrenchForce = scene.control === 'forces' ? null : arrow(0xe6550d);
const wrenchTorque = scene.control === 'forces' ? null : arrow(0x3182bd);
function setArrow(a, origin, v, scale) {
  const len = Math.hypot(v[0], v[1], v[2]) * scale;
  a.visible = len > 1e-4;
  if (!a.visible) return;
  a.position.set(...origin);
  a.setDirection(new THREE.Vector3(...v).normalize());
  a.setLength(len, Math.min(0.06, 0.3 * len), Math.min(0.035, 0.2 * len));
}

// --- the robot: one group per body, placed at each frame ---
const robotLayer = body ? layer('robot', 'robot') : null;
const bodyGroups = [];
if (body) {
  const mat = new THREE.MeshLambertMaterial({ color: 0xb8c0c8, side: THREE.DoubleSide });
  const meshGeoms = body.meshes.map((m) => {
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.Float32BufferAttribute(m.positions, 3));
    g.setIndex(m.indices);
    g.computeVertexNormals();
    return g;
  });
  for (let b = 0; b < body.bodies.length; b++) {
    const g = new THREE.Group();
    g.name = body.bodies[b];
    robotLayer.add(g);
    bodyGroups.push(g);
  }
  for (const s of body.shapes) {
    let geom;
    const [a, b, c] = s.size;
    switch (s.kind) {
      case 'box': geom = new THREE.BoxGeometry(a, b, c); break;
      case 'cylinder': geom = new THREE.CylinderGeometry(a, a, b, 20).rotateX(Math.PI / 2); break;
      case 'capsule': geom = new THREE.CapsuleGeometry(a, b, 4, 16).rotateX(Math.PI / 2); break;
      case 'sphere': geom = new THREE.SphereGeometry(a, 20, 14); break;
      default: geom = meshGeoms[s.mesh];
    }
    const m = new THREE.Mesh(geom, mat);
    if (s.kind === 'mesh') m.scale.set(a, b, c);
    m.position.set(s.pose[0], s.pose[1], s.pose[2]);
    m.quaternion.set(s.pose[3], s.pose[4], s.pose[5], s.pose[6]);
    bodyGroups[s.body].add(m);
  }
}

// --- swing paths ---
if (scene.swings.length) {
  const swingLayer = layer('swings', 'swing paths');
  for (const s of scene.swings) {
    const g = new THREE.BufferGeometry().setFromPoints(s.points.map((p) => new THREE.Vector3(...p)));
    swingLayer.add(new THREE.Line(g, new THREE.LineBasicMaterial({ color: effectorColor(s.effector) })));
  }
}

// --- the side panel: c, c_dot, L against time with a cursor ---
const SVG = 'http://www.w3.org/2000/svg';
const cursors = [];
// x, y, z.
const COLORS = ['#d62728', '#2ca02c', '#1f77b4'];
function plot(title, series, unit) {
  const W = 310, H = 100, L = 38, R = 6, T = 14, B = 16;
  const svg = document.createElementNS(SVG, 'svg');
  svg.setAttribute('class', 'plot');
  svg.setAttribute('width', W);
  svg.setAttribute('height', H);
  const vals = series.flat();
  let lo = Math.min(...vals), hi = Math.max(...vals);
  if (!(hi - lo > 1e-9)) { lo -= 1; hi += 1; }
  const x = (t) => L + (W - L - R) * (duration > 0 ? t / duration : 0);
  const y = (v) => T + (H - T - B) * (1 - (v - lo) / (hi - lo));
  const el = (name, attrs, text) => {
    const e = document.createElementNS(SVG, name);
    for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
    if (text !== undefined) e.textContent = text;
    svg.append(e);
    return e;
  };
  el('rect', { x: L, y: T, width: W - L - R, height: H - T - B, fill: 'none', stroke: '#bbb' });
  const label = el('text', { x: L, y: 10 }, `${title} (${unit}) `);
  ['x', 'y', 'z'].forEach((axis, j) => {
    const span = document.createElementNS(SVG, 'tspan');
    span.setAttribute('fill', COLORS[j]);
    span.textContent = ` ${axis}`;
    label.append(span);
  });
  el('text', { x: 2, y: T + 8 }, hi.toPrecision(3));
  el('text', { x: 2, y: H - B }, lo.toPrecision(3));
  el('text', { x: W - R - 30, y: H - 4 }, `${duration.toFixed(1)} s`);
  COLORS.forEach((color, j) => {
    const d = plan.times.map((t, i) => `${i ? 'L' : 'M'}${x(t).toFixed(1)},${y(series[i][j]).toFixed(1)}`).join('');
    el('path', { d, fill: 'none', stroke: color, 'stroke-width': 1.2 });
  });
  const cursor = el('line', { x1: L, x2: L, y1: T, y2: H - B, stroke: '#000', 'stroke-width': 1 });
  cursors.push({ cursor, x });
  document.getElementById('plots').append(svg);
}
plot('c', plan.com, 'm');
plot('c_dot', plan.com_velocity, 'm/s');
plot('L', plan.angular_momentum, 'kg m²/s');
document.getElementById('heading').textContent = `${scene.scenario} on ${scene.robot}`;
document.getElementById('meta').textContent =
  `${scene.control} formulation, plan ${scene.status}, ${duration.toFixed(2)} s, ${scene.phases.length} phases` +
  (body ? `, ${body.joint_count} joints, ${body.times.length} frames` : '');
if (scene.whole_body_verdict) {
  const v = document.createElement('div');
  v.id = 'verdict';
  v.textContent = `whole body: ${scene.whole_body_verdict}`;
  v.style.color = scene.whole_body_verdict === 'every task followed' ? '#2a7a2a' : '#b00020';
  document.getElementById('meta').after(v);
}
document.getElementById('notes').textContent = scene.notes.join(' ');

// --- time ---
// The index of the last sample at or before t (times ascending).
function lastAtOrBefore(times, t) {
  let lo = 0, hi = times.length - 1;
  if (t <= times[0]) return 0;
  if (t >= times[hi]) return hi;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (times[mid] <= t) lo = mid; else hi = mid;
  }
  return lo;
}
const qa = new THREE.Quaternion(), qb = new THREE.Quaternion();
function placeRobot(t) {
  const i = lastAtOrBefore(body.times, t);
  const j = Math.min(i + 1, body.times.length - 1);
  const span = body.times[j] - body.times[i];
  const s = span > 0 ? Math.min(Math.max((t - body.times[i]) / span, 0), 1) : 0;
  const a = body.poses[i], b = body.poses[j];
  for (let k = 0; k < bodyGroups.length; k++) {
    const o = 7 * k;
    bodyGroups[k].position.set(
      a[o] + s * (b[o] - a[o]), a[o + 1] + s * (b[o + 1] - a[o + 1]), a[o + 2] + s * (b[o + 2] - a[o + 2]));
    qa.set(a[o + 3], a[o + 4], a[o + 5], a[o + 6]);
    qb.set(b[o + 3], b[o + 4], b[o + 5], b[o + 6]);
    bodyGroups[k].quaternion.slerpQuaternions(qa, qb, s);
  }
}
function phaseAt(t) {
  const k = scene.phases.findIndex((p) => t < p.end);
  return k < 0 ? scene.phases.length - 1 : k;
}
function comAt(t) {
  const i = lastAtOrBefore(plan.times, t);
  const j = Math.min(i + 1, plan.times.length - 1);
  const span = plan.times[j] - plan.times[i];
  const s = span > 0 ? Math.min(Math.max((t - plan.times[i]) / span, 0), 1) : 0;
  return [0, 1, 2].map((d) => plan.com[i][d] + s * (plan.com[j][d] - plan.com[i][d]));
}

const slider = document.getElementById('slider');
slider.max = String(duration);
const state = {
  ready: false,
  time: 0,
  duration,
  frames: body ? body.times.length : plan.times.length,
  jointCount: body ? body.joint_count : 0,
  playing: false,
  speed: 1,
  layers: Object.keys(layers),
  setTime,
  screenBox,
  play: () => setPlaying(true),
  pause: () => setPlaying(false),
};
window.strideViewer = state;

function setTime(t) {
  t = Math.min(Math.max(Number(t) || 0, 0), duration);
  state.time = t;
  slider.value = String(t);
  document.getElementById('time').textContent = `t = ${t.toFixed(3)} s`;
  if (body) placeRobot(t);
  const c = comAt(t);
  comBall.position.set(...c);
  comShadow.position.set(c[0], c[1], floorZ + 0.002);
  comDrop.geometry.setFromPoints([new THREE.Vector3(...c), new THREE.Vector3(c[0], c[1], floorZ)]);
  comDrop.computeLineDistances();
  const k = phaseAt(t);
  for (const { surface, mesh } of patchMeshes) mesh.material.opacity = surface.phases.includes(k) ? 0.9 : 0.25;
  const n = lastAtOrBefore(plan.times, t);
  if (scene.control === 'forces') {
    const node = plan.point_forces[n] ?? [];
    arrows.forEach((a, i) => {
      if (i < node.length) setArrow(a, node[i].slice(0, 3), node[i].slice(3), FORCE_SCALE);
      else a.visible = false;
    });
  } else {
    setArrow(wrenchForce, c, plan.force[n], FORCE_SCALE);
    // A torque of one body weight times 1 m is drawn 1 m long.
    setArrow(wrenchTorque, c, plan.torque[n], FORCE_SCALE);
  }
  for (const { cursor, x } of cursors) {
    cursor.setAttribute('x1', x(t));
    cursor.setAttribute('x2', x(t));
  }
  render();
}

// The canvas pixel box of a layer's content (for tests: where the robot is on screen).
function screenBox(name) {
  const r = renderer.domElement;
  const out = { x0: Infinity, y0: Infinity, x1: -Infinity, y1: -Infinity };
  if (!layers[name]) return out;
  const box = new THREE.Box3().setFromObject(layers[name]);
  if (box.isEmpty()) return out;
  for (let i = 0; i < 8; i++) {
    const p = new THREE.Vector3(i & 1 ? box.max.x : box.min.x, i & 2 ? box.max.y : box.min.y, i & 4 ? box.max.z : box.min.z);
    p.project(camera);
    const x = (p.x + 1) / 2 * r.width, y = (1 - p.y) / 2 * r.height;
    out.x0 = Math.min(out.x0, x); out.x1 = Math.max(out.x1, x);
    out.y0 = Math.min(out.y0, y); out.y1 = Math.max(out.y1, y);
  }
  return out;
}

function render() {
  renderer.render(world, camera);
}

function resize() {
  const w = stage.clientWidth, h = stage.clientHeight;
  renderer.setSize(w, h);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
  render();
}

// The camera looks at the motion from the front-left, far enough to see all of it: the CoM path,
// the surfaces and the robot at its first, middle and last frames.
function fitCamera() {
  const box = new THREE.Box3();
  for (const c of plan.com) box.expandByPoint(new THREE.Vector3(...c));
  for (const s of scene.surfaces) for (const v of s.vertices) box.expandByPoint(new THREE.Vector3(...v));
  if (body) {
    for (const t of [0, duration / 2, duration]) {
      placeRobot(t);
      box.union(new THREE.Box3().setFromObject(robotLayer));
    }
  }
  const center = box.getCenter(new THREE.Vector3());
  const radius = Math.max(box.getSize(new THREE.Vector3()).length() / 2, 0.75);
  // The half-angle of the narrower of the two fields of view.
  const half = THREE.MathUtils.degToRad(camera.fov / 2);
  const narrow = camera.aspect < 1 ? Math.atan(Math.tan(half) * camera.aspect) : half;
  controls.target.copy(center);
  camera.position.copy(center).add(new THREE.Vector3(0.35, -1.0, 0.45).normalize().multiplyScalar(radius / Math.sin(narrow)));
  camera.far = Math.max(200, 10 * radius);
  camera.updateProjectionMatrix();
  controls.update();
}
controls.addEventListener('change', render);

// --- playback ---
const playButton = document.getElementById('play');
function setPlaying(on) {
  state.playing = on;
  playButton.textContent = on ? 'Pause' : 'Play';
  last = performance.now();
}
let last = performance.now();
function tick(now) {
  if (state.playing) {
    const t = state.time + ((now - last) / 1000) * state.speed;
    setTime(t > duration ? 0 : t);
  }
  last = now;
  requestAnimationFrame(tick);
}
playButton.addEventListener('click', () => setPlaying(!state.playing));
slider.addEventListener('input', () => setTime(parseFloat(slider.value)));
document.getElementById('speed').addEventListener('change', (e) => { state.speed = parseFloat(e.target.value); });
window.addEventListener('resize', resize);

resize();
fitCamera();
setTime(0);
requestAnimationFrame(tick);
state.ready = true;
