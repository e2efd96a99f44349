// comand's live view: the robot from its URDF at the estimated pose (and the simulator's ground
// truth as a ghost), the scene of /scene (footstep plan, CoM, CoP, support polygon, swing
// reference), status, controls, gains and live plots. docs/viewer.md.
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { STLLoader } from 'three/examples/jsm/loaders/STLLoader.js';
import { ColladaLoader } from 'three/examples/jsm/loaders/ColladaLoader.js';
import { OBJLoader } from 'three/examples/jsm/loaders/OBJLoader.js';
import URDFLoader from 'urdf-loader';
import uPlot from 'uplot';
import { FoxgloveConnection } from './foxglove.js';

const $ = (id) => document.getElementById(id);
const wsUrl = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`;

// ---- 3D scene (z up, as the robot's world frame) ----
const query = new URLSearchParams(location.search);
const renderer = new THREE.WebGLRenderer({ antialias: query.get('aa') !== '0', preserveDrawingBuffer: true });
$('view').appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x30343a);
const camera = new THREE.PerspectiveCamera(45, 1, 0.01, 100);
camera.up.set(0, 0, 1);
camera.position.set(1.6, -1.6, 1.1);
const orbit = new OrbitControls(camera, renderer.domElement);
orbit.target.set(0, 0, 0.45);
scene.add(new THREE.HemisphereLight(0xffffff, 0x444444, 2.0));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(2, -3, 5);
scene.add(sun);
const grid = new THREE.GridHelper(10, 50, 0x888888, 0x555555);
grid.rotation.x = Math.PI / 2;
scene.add(grid);

// ---- terrain (/terrain.json: the ground the simulator uses) ----
// flat: the grid at z = 0; slope: two planes (flat before start_m along the direction, inclined
// after); rough: the height field with the simulator's triangulation (Bullet's quad split), on a
// floor 1 mm below its lowest sample. The mesh is in the simulator's world frame.
let terrainMesh = null;
function terrainMaterial() {
  return new THREE.MeshStandardMaterial({ color: 0x8a7f6a, roughness: 0.95, side: THREE.DoubleSide, flatShading: true });
}
function buildTerrain(t) {
  const g = new THREE.Group();
  g.name = 'terrain';
  if (t.kind === 'slope') {
    const a = (t.angle_deg * Math.PI) / 180, d = (t.direction_deg * Math.PI) / 180;
    const L = 6, start = t.start_m ?? -L;
    // Vertices in (along, across) coordinates, rotated to the direction.
    const pt = (u, v, h) => [u * Math.cos(d) - v * Math.sin(d), u * Math.sin(d) + v * Math.cos(d), h];
    const h = (u) => (t.start_m === null ? Math.tan(a) * u : u < t.start_m ? 0 : Math.tan(a) * (u - t.start_m));
    const us = t.start_m === null ? [-L, L] : [Math.min(-L, start - 1), start, Math.max(L, start + 1)];
    const pos = [];
    for (let i = 0; i + 1 < us.length; i += 1) {
      const [u0, u1] = [us[i], us[i + 1]];
      const q = [pt(u0, -L, h(u0)), pt(u1, -L, h(u1)), pt(u1, L, h(u1)), pt(u0, L, h(u0))];
      pos.push(...q[0], ...q[1], ...q[2], ...q[0], ...q[2], ...q[3]);
    }
    const geo = new THREE.BufferGeometry();
    geo.setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
    geo.computeVertexNormals();
    g.add(new THREE.Mesh(geo, terrainMaterial()));
  } else if (t.kind === 'rough') {
    const { nx, ny, x0, y0, resolution_m: dx, heights } = t;
    const pos = new Float32Array(nx * ny * 3);
    for (let j = 0; j < ny; j += 1) {
      for (let i = 0; i < nx; i += 1) {
        const k = j * nx + i;
        pos[3 * k] = x0 + i * dx; pos[3 * k + 1] = y0 + j * dx; pos[3 * k + 2] = heights[k];
      }
    }
    // Bullet's split of a quad: (i,j)-(i+1,j)-(i,j+1) and (i+1,j)-(i+1,j+1)-(i,j+1) (sim/terrain.cpp).
    const idx = [];
    for (let j = 0; j + 1 < ny; j += 1) {
      for (let i = 0; i + 1 < nx; i += 1) {
        const a = j * nx + i, b = a + 1, c = a + nx, e = c + 1;
        idx.push(a, b, c, b, e, c);
      }
    }
    const geo = new THREE.BufferGeometry();
    geo.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    geo.setIndex(idx);
    geo.computeVertexNormals();
    g.add(new THREE.Mesh(geo, terrainMaterial()));
    const floor = new THREE.Mesh(new THREE.PlaneGeometry(40, 40), new THREE.MeshStandardMaterial({ color: 0x4a4f55, side: THREE.DoubleSide }));
    floor.position.z = t.floor_m;
    g.add(floor);
  }
  return g;
}
// Height of the drawn ground at (x, y): a ray straight down onto the terrain mesh (the grid at z = 0
// when flat). For tests and the status line.
function groundHeight(x, y) {
  if (!terrainMesh || terrainMesh.children.length === 0) return 0;
  terrainMesh.updateMatrixWorld(true);
  const ray = new THREE.Raycaster(new THREE.Vector3(x, y, 100), new THREE.Vector3(0, 0, -1));
  const hit = ray.intersectObject(terrainMesh, true)[0];
  return hit ? hit.point.z : null;
}
async function loadTerrain() {
  const t = await (await fetch('terrain.json')).json();
  terrainMesh = buildTerrain(t);
  scene.add(terrainMesh);
  grid.visible = t.kind === 'flat';
  const what = !t.known ? 'unknown (flat grid at z = 0)' : t.kind === 'slope'
    ? `slope ${t.angle_deg}° towards ${t.direction_deg}°${t.start_m === null ? '' : ` from ${t.start_m} m`}`
    : t.kind === 'rough' ? `rough height field ${t.nx} × ${t.ny} at ${t.resolution_m * 100} cm, ${t.heights.reduce((a, b) => Math.min(a, b)).toFixed(3)} to ${t.heights.reduce((a, b) => Math.max(a, b)).toFixed(3)} m` : 'flat';
  $('terrain').textContent = `${what}${t.known ? `, μ ${t.friction}` : ''}`;
  return t;
}

function resize() {
  const el = $('view');
  renderer.setSize(el.clientWidth, el.clientHeight);
  camera.aspect = el.clientWidth / Math.max(1, el.clientHeight);
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();

// ---- state exposed for tests and the console ----
const viewer = {
  connected: false,
  robot: null,
  truth: null,
  state: null,
  stateTimes: [],     // receive times (ms) of the last state messages
  stateCount: 0,      // state messages received
  stateLog: [],       // [received, sent_unix_s] of the last 400 state messages
  tf: new Map(),      // time_s -> {link: [x, y, z, qx, qy, qz, qw]} of the daemon's forward kinematics
  truthTf: new Map(), // the same for the simulator's ground truth (/truth/tf, on demand)
  entities: new Map(),
  frozen: false,
  visualMeshes: 0,
  meshWarnings: [],   // {link, file, reason} of every mesh visual that could not be drawn
  meshesSettled: false,
  lastReply: null,
  lastGainReply: null,
};
window.comandViewer = viewer;
viewer.groundHeight = groundHeight;

// World positions of every URDF link as the page draws it.
viewer.linkPositions = (which = 'robot') => {
  const out = {};
  const robot = which === 'truth' ? viewer.truth : viewer.robot;
  if (!robot) return out;
  robot.updateMatrixWorld(true);
  const p = new THREE.Vector3();
  for (const [name, link] of Object.entries(robot.links)) {
    link.getWorldPosition(p);
    out[name] = [p.x, p.y, p.z];
  }
  return out;
};
viewer.stateRateHz = () => {
  const t = viewer.stateTimes;
  return t.length < 2 ? 0 : (1000 * (t.length - 1)) / (t[t.length - 1] - t[0]);
};
viewer.plots = null;  // set below (the live plots: keys, raw data, the uPlot)
viewer.entityMeshes = (id) => {
  const g = viewer.entities.get(id);
  return g ? g.children.length : 0;
};

// ---- the robot ----
function countVisuals(robot) {
  let n = 0;
  robot.traverse((o) => { if (o.isURDFVisual) n += 1; });
  return n;
}

// Mesh visuals: STL, Collada (.dae) and OBJ, fetched from comand's /mesh/ (docs/viewer.md
// "Meshes"). A mesh that cannot be loaded (missing, refused, unreadable, no loader for its
// format) leaves its visual empty with a marker; once every load has ended the page lists each
// such visual with its link, file and reason (meshWarnings, the warnings box), and draws the rest.
const meshLoads = { pending: 0, waiters: [] };
function meshLoadEnded() {
  meshLoads.pending -= 1;
  if (meshLoads.pending === 0) for (const w of meshLoads.waiters.splice(0)) w();
}
function meshesSettled() {
  return meshLoads.pending === 0 ? Promise.resolve() : new Promise((r) => meshLoads.waiters.push(r));
}
function loadMesh(url, manager, done) {
  meshLoads.pending += 1;
  let ended = false;  // a loader's onLoad that throws calls onError too: end each load once
  const failed = (reason) => {
    if (ended) return;
    ended = true;
    const marker = new THREE.Group();
    marker.name = 'mesh-not-loaded';
    marker.userData.meshError = { url, reason };
    done(marker);
    meshLoadEnded();
  };
  const ok = (obj) => {
    if (ended) return;
    if (!obj) { failed('the file holds no geometry'); return; }
    ended = true;
    try {
      // A mesh without normals (Collada and OBJ files may have none) would be drawn black.
      obj.traverse((o) => { if (o.isMesh && !o.geometry.attributes.normal) o.geometry.computeVertexNormals(); });
      done(obj);
    } finally {
      meshLoadEnded();
    }
  };
  const error = (e) => failed(e?.response
    ? `HTTP ${e.response.status} ${e.response.statusText} for ${new URL(e.response.url || url, location.href).pathname}`
    : (e?.message ?? String(e)));
  const ext = (url.match(/\.([A-Za-z0-9]+)$/)?.[1] ?? '').toLowerCase();
  if (ext === 'stl') {
    // Normals from the triangles' winding: many STL writers leave the stored ones zero, which
    // would draw the mesh black.
    new STLLoader(manager).load(url, (g) => { g.computeVertexNormals(); ok(new THREE.Mesh(g, new THREE.MeshPhongMaterial())); }, undefined, error);
  } else if (ext === 'dae') {
    new ColladaLoader(manager).load(url, (d) => ok(d?.scene), undefined, error);
  } else if (ext === 'obj') {
    new OBJLoader(manager).load(url, ok, undefined, error);
  } else {
    failed(`no loader for '.${ext}' files (STL, Collada .dae and OBJ are drawn)`);
  }
}

// Every mesh visual that has no geometry after the loads ended, with its link and file.
function meshWarnings(robot) {
  const out = [];
  robot.traverse((v) => {
    if (!v.isURDFVisual) return;
    const mesh = v.urdfNode?.querySelector('geometry > mesh');
    if (!mesh) return;
    const link = v.parent?.urdfName ?? '?';
    const file = mesh.getAttribute('filename');
    const marker = v.children.find((c) => c.userData.meshError);
    if (marker) out.push({ link, file, reason: marker.userData.meshError.reason });
    else if (v.children.length === 0) out.push({ link, file, reason: 'its package:// name could not be resolved' });
  });
  return out;
}

function showMeshWarnings(list) {
  const el = $('warnings');
  el.hidden = list.length === 0;
  el.innerHTML = list.map((w) => `<div>link <b>${w.link}</b>: mesh ${w.file} not drawn: ${w.reason}</div>`).join('');
  for (const w of list) console.warn(`comand viewer: link ${w.link}: mesh ${w.file} not drawn: ${w.reason}`);
}

async function loadRobot() {
  const urdf = await (await fetch('robot.urdf')).text();
  const loader = new URDFLoader();
  // Mesh visuals: package://PKG/rest and names relative to the URDF, served by comand from the
  // robot's mesh folders (docs/viewer.md "Meshes").
  loader.packages = (pkg) => `mesh/package/${encodeURIComponent(pkg)}`;
  loader.loadMeshCb = loadMesh;
  const robot = loader.parse(urdf, 'mesh/urdf/');
  scene.add(robot);
  viewer.robot = robot;
  viewer.visualMeshes = countVisuals(robot);
  // The ground-truth ghost: a copy (meshes shared, not fetched twice) once the meshes are in.
  meshesSettled().then(() => {
    viewer.meshWarnings = meshWarnings(robot);
    showMeshWarnings(viewer.meshWarnings);
    const truth = robot.clone(true);
    truth.traverse((o) => {
      if (o.isMesh) {
        o.material = new THREE.MeshStandardMaterial({ color: 0x40c0ff, transparent: true, opacity: 0.25, depthWrite: false });
      }
    });
    truth.visible = false;
    scene.add(truth);
    viewer.truth = truth;
    viewer.meshesSettled = true;
  });
}

// The state's base pose is that of the robot's base frame: its base link (robot.yaml base_link,
// which need not be the URDF's root) turned by base_rotation (/config.json, the model's
// sole-aligned base axes). The root is placed so that the base link lands where that pose says.
const poseTmp = { world: new THREE.Matrix4(), rootToBase: new THREE.Matrix4(), baseRot: new THREE.Matrix4(),
  p: new THREE.Vector3(), q: new THREE.Quaternion(), one: new THREE.Vector3(1, 1, 1) };
function applyPose(robot, pos, quatWxyz, names, q) {
  for (let i = 0; i < names.length; i += 1) robot.setJointValue(names[i], q[i]);
  const t = poseTmp;
  t.p.set(pos[0], pos[1], pos[2]);
  t.q.set(quatWxyz[1], quatWxyz[2], quatWxyz[3], quatWxyz[0]).normalize();
  t.world.compose(t.p, t.q, t.one);
  const r = viewer.config?.base_rotation_xyzw;
  if (r) t.world.multiply(t.baseRot.makeRotationFromQuaternion(t.q.set(r[0], r[1], r[2], r[3]).normalize()).transpose());
  // The base link's pose relative to the root, at these joint angles.
  t.rootToBase.identity();
  const base = robot.links[viewer.config?.base_link];
  for (let o = base; o && o !== robot; o = o.parent) {
    o.updateMatrix();
    t.rootToBase.premultiply(o.matrix);
  }
  t.world.multiply(t.rootToBase.invert());
  t.world.decompose(robot.position, robot.quaternion, t.p);
}

// Mesh visuals as drawn (tests): link, file, vertex count, world-space bounds and vertex centroid.
viewer.meshVisuals = () => {
  const out = [];
  if (!viewer.robot) return out;
  viewer.robot.updateMatrixWorld(true);
  const p = new THREE.Vector3();
  viewer.robot.traverse((v) => {
    if (!v.isURDFVisual) return;
    const mesh = v.urdfNode?.querySelector('geometry > mesh');
    if (!mesh) return;
    const r = { link: v.parent?.urdfName, file: mesh.getAttribute('filename'), vertices: 0, meshes: 0,
      min: [Infinity, Infinity, Infinity], max: [-Infinity, -Infinity, -Infinity], centroid: [0, 0, 0] };
    v.traverse((o) => {
      if (!o.isMesh) return;
      r.meshes += 1;
      const pos = o.geometry.attributes.position;
      for (let i = 0; i < pos.count; i += 1) {
        p.fromBufferAttribute(pos, i).applyMatrix4(o.matrixWorld);
        const a = p.toArray();
        for (let k = 0; k < 3; k += 1) {
          r.min[k] = Math.min(r.min[k], a[k]); r.max[k] = Math.max(r.max[k], a[k]); r.centroid[k] += a[k];
        }
      }
      r.vertices += pos.count;
    });
    if (r.vertices) r.centroid = r.centroid.map((c) => c / r.vertices);
    out.push(r);
  });
  return out;
};

// Renders only the mesh visual(s) of `link` (tests): how many pixels of the 3D view they cover
// and whether the pixel at their vertex centroid is drawn. The next frame draws everything again.
viewer.drawnPixels = (link) => {
  const hidden = [];
  const hide = (o) => { if (o.visible) { o.visible = false; hidden.push(o); } };
  for (const o of scene.children) if (o !== viewer.robot && !o.isLight) hide(o);
  viewer.robot.traverse((v) => { if (v.isURDFVisual && v.parent?.urdfName !== link) hide(v); });
  const bg = scene.background;
  scene.background = new THREE.Color(0, 0, 0);
  renderer.render(scene, camera);
  const c = renderer.domElement;
  const g = Object.assign(document.createElement('canvas'), { width: c.width, height: c.height }).getContext('2d');
  g.drawImage(c, 0, 0);
  const d = g.getImageData(0, 0, c.width, c.height).data;
  let lit = 0;
  for (let i = 0; i < d.length; i += 4) if (d[i] + d[i + 1] + d[i + 2] > 0) lit += 1;
  const mv = viewer.meshVisuals().find((m) => m.link === link);
  let centre = false;
  if (mv) {
    const s = new THREE.Vector3(...mv.centroid).project(camera);
    const x = Math.round((s.x + 1) / 2 * c.width), y = Math.round((1 - s.y) / 2 * c.height);
    const k = 4 * (y * c.width + x);
    centre = x >= 0 && y >= 0 && x < c.width && y < c.height && d[k] + d[k + 1] + d[k + 2] > 0;
  }
  scene.background = bg;
  for (const o of hidden) o.visible = true;
  return { lit, centre };
};

// ---- SceneUpdate entities ----
const trails = { swing: [], com: [] };
function color(c) { return new THREE.Color(c.r, c.g, c.b); }
function material(c) {
  return new THREE.MeshStandardMaterial({ color: color(c), transparent: c.a < 1, opacity: c.a });
}
function quat(o) { return new THREE.Quaternion(o.x, o.y, o.z, o.w); }
function setPose(obj, p) {
  obj.position.set(p.position.x, p.position.y, p.position.z);
  obj.quaternion.copy(quat(p.orientation));
}
function disposeGroup(g) {
  g.traverse((o) => { o.geometry?.dispose(); o.material?.dispose?.(); });
}

function drawEntity(e) {
  const old = viewer.entities.get(e.id);
  if (old) { scene.remove(old); disposeGroup(old); }
  const g = new THREE.Group();
  g.name = e.id;
  for (const c of e.cubes) {
    const m = new THREE.Mesh(new THREE.BoxGeometry(c.size.x, c.size.y, c.size.z), material(c.color));
    setPose(m, c.pose);
    g.add(m);
  }
  for (const s of e.spheres) {
    const m = new THREE.Mesh(new THREE.SphereGeometry(s.size.x / 2, 16, 12), material(s.color));
    setPose(m, s.pose);
    g.add(m);
  }
  for (const l of e.lines) {
    const pts = l.points.map((p) => new THREE.Vector3(p.x, p.y, p.z));
    const geo = new THREE.BufferGeometry().setFromPoints(pts);
    const mat = new THREE.LineBasicMaterial({ color: color(l.color) });
    g.add(l.type === 1 ? new THREE.LineLoop(geo, mat) : l.type === 2 ? new THREE.LineSegments(geo, mat) : new THREE.Line(geo, mat));
  }
  for (const a of e.arrows) {
    const dir = new THREE.Vector3(1, 0, 0).applyQuaternion(quat(a.pose.orientation));
    const origin = new THREE.Vector3(a.pose.position.x, a.pose.position.y, a.pose.position.z);
    g.add(new THREE.ArrowHelper(dir, origin, a.shaft_length + a.head_length, color(a.color).getHex(), a.head_length, a.head_diameter));
  }
  scene.add(g);
  viewer.entities.set(e.id, g);
}

function drawTrail(id, points, hex) {
  const old = viewer.entities.get(id);
  if (old) { scene.remove(old); disposeGroup(old); }
  const g = new THREE.Group();
  if (points.length > 1) {
    const geo = new THREE.BufferGeometry().setFromPoints(points.map((p) => new THREE.Vector3(...p)));
    g.add(new THREE.Line(geo, new THREE.LineBasicMaterial({ color: hex })));
  }
  scene.add(g);
  viewer.entities.set(id, g);
}

// ---- status panel ----
const fmt = (v, d = 3) => (typeof v === 'number' ? v.toFixed(d) : String(v));
function showState(s) {
  const rows = [
    ['state', `<b class="${s.supervisor_state === 'estop' || s.supervisor_state === 'damping' ? 'bad' : 'good'}" id="sv_state">${s.supervisor_state}</b>`],
    ['fault', s.fault + (s.hal_fault !== 'none' ? ` (HAL: ${s.hal_fault})` : '')],
    ['gait', `${s.gait_phase}, support ${s.support}, steps ${s.steps}`],
    ['controller', `${s.controller_status}, QP ${s.qp_status} (${s.qp_iterations} it)`],
    ['command', `vx ${fmt(s.cmd.vx, 2)} m/s, vy ${fmt(s.cmd.vy, 2)} m/s, wz ${fmt(s.cmd.wz, 2)} rad/s`],
    ['CoM', s.com.map((v) => fmt(v)).join(', ') + ' m'],
    ['timing', `cycle ${fmt(s.timing_us.cycle, 0)} µs (est ${fmt(s.timing_us.estimator, 0)}, MPC ${fmt(s.timing_us.mpc, 0)}, WBC ${fmt(s.timing_us.wbc, 0)}), latency ${fmt(s.timing_us.latency, 0)} µs`],
    ['counters', Object.entries(s.counters).map(([k, v]) => `${k} ${fmt(v, k === 'max_stall_s' ? 3 : 0)}`).join(', ')],
    ['time', `${fmt(s.time_s, 2)} s (sim ${fmt(s.sim_time_s, 2)} s), state ${fmt(viewer.stateRateHz(), 0)} Hz`],
  ];
  $('status').innerHTML = rows.map(([k, v]) => `<tr><td>${k}</td><td>${v}</td></tr>`).join('');
}

// ---- plots ----
const plotWindow = 500; // samples (10 s at 50 Hz)
const series = { t: [] };
const plots = [];
viewer.plots = plots;
function flatten(obj, prefix, out) {
  for (const [k, v] of Object.entries(obj)) {
    const key = prefix ? `${prefix}.${k}` : k;
    if (typeof v === 'number') out[key] = v;
    else if (Array.isArray(v) && v.every((x) => typeof x === 'number')) v.forEach((x, i) => { out[`${key}[${i}]`] = x; });
    else if (v && typeof v === 'object' && k !== 'joints' && k !== 'plan') flatten(v, key, out);
  }
  return out;
}
function recordSeries(s) {
  const flat = flatten(s, '', {});
  s.joints.names.forEach((n, i) => { flat[`q.${n}`] = s.joints.q[i]; flat[`tau.${n}`] = s.joints.tau[i]; });
  const sel = $('channel');
  if (sel.options.length === 0) {
    for (const k of Object.keys(flat).sort()) sel.add(new Option(k, k));
  }
  if (series.t.length > 0 && s.time_s === series.t[series.t.length - 1]) return;  // a paused replay
  series.t.push(s.time_s);
  if (series.t.length > plotWindow) series.t.shift();
  for (const p of plots) {
    p.data.forEach((arr, i) => {
      arr.push(flat[p.keys[i]] ?? null);
      if (arr.length > plotWindow) arr.shift();
    });
  }
}
function addPlot(keys) {
  const data = keys.map(() => []);
  const n = series.t.length;
  data.forEach((a) => { for (let i = 0; i < n; i += 1) a.push(null); });
  const colors = ['#d22', '#22d', '#2a2', '#a2a'];
  const opts = {
    width: 440, height: 170, title: keys.join(', '),
    scales: { x: { time: false } },
    series: [{ label: 't (s)' }, ...keys.map((k, i) => ({ label: k, stroke: colors[i % colors.length] }))],
  };
  const u = new uPlot(opts, [series.t.slice(), ...data], $('plot_area'));
  plots.push({ keys, data, u });
}
function redrawPlots() {
  for (const p of plots) p.u.setData([series.t.slice(), ...p.data.map((a) => a.slice())]);
}
$('add_plot').onclick = () => addPlot([$('channel').value]);
$('clear_plots').onclick = () => { for (const p of plots) p.u.destroy(); plots.length = 0; };

// ---- controls ----
let conn = null;
function reply(el, r, what) {
  const text = r.ok ? `${what}: ok (${r.result.state ?? 'done'})` : `${r.error.code}: ${r.error.message}`;
  el.textContent = text;
  el.className = r.ok ? 'good' : 'bad';
  return text;
}
async function send(cmd, args = {}) {
  try {
    const r = await conn.request(cmd, args);
    viewer.lastReply = reply($('reply'), r, cmd);
    return r;
  } catch (e) {
    $('reply').textContent = `${cmd}: ${e.message}`;
    return null;
  }
}
viewer.send = send;
$('estop').onclick = () => send('estop');
$('reset').onclick = () => send('reset');
$('stop').onclick = () => send('stop');
$('walk').onclick = () => send('walk', { vx: +$('vx').value, vy: +$('vy').value, wz: +$('wz').value });

const keys = new Set();
// The gamepad's last command: a pad at rest (sticks in the dead zone) sends nothing until moved.
let lastWalk = JSON.stringify({ vx: 0, vy: 0, wz: 0 });
function keyCommand() {
  const vx = (keys.has('w') ? 0.2 : 0) - (keys.has('s') ? 0.1 : 0);
  const vy = (keys.has('a') ? 0.1 : 0) - (keys.has('d') ? 0.1 : 0);
  const wz = (keys.has('q') ? 0.3 : 0) - (keys.has('e') ? 0.3 : 0);
  return { vx, vy, wz };
}
window.addEventListener('keydown', (ev) => {
  if (ev.target.tagName === 'INPUT') return;
  const k = ev.key.toLowerCase();
  if (k === ' ') { ev.preventDefault(); send('estop'); return; }
  if (k === 'x') { send('stop'); return; }
  if ('wasdqe'.includes(k) && !keys.has(k)) {
    keys.add(k);
    const c = keyCommand();
    send('walk', c);
  }
});
window.addEventListener('keyup', (ev) => {
  const k = ev.key.toLowerCase();
  if (keys.delete(k)) send('walk', keyCommand());
});
function pollGamepad() {
  const pads = navigator.getGamepads ? navigator.getGamepads() : [];
  const p = pads && [...pads].find((g) => g);
  if (!p) return;
  const dz = (v) => (Math.abs(v) < 0.15 ? 0 : v);
  const c = { vx: +(-dz(p.axes[1]) * 0.4).toFixed(2), vy: +(-dz(p.axes[0]) * 0.2).toFixed(2), wz: +(-dz(p.axes[2] ?? 0) * 0.6).toFixed(2) };
  const key = JSON.stringify(c);
  if (key !== lastWalk) { lastWalk = key; send('walk', c); }
  if (p.buttons[1]?.pressed) send('estop');
}

// ---- gains ----
async function listGains() {
  const r = await conn.request('gains_list', $('gain_filter').value ? { prefix: $('gain_filter').value } : {});
  if (!r.ok) { reply($('gain_reply'), r, 'gains'); return; }
  const rows = r.result.params.map((p) => `<tr><td title="${p.doc}">${p.name}</td>` +
    `<td><input data-name="${p.name}" value="${p.value}"></td><td>${p.unit}</td><td>[${p.min}, ${p.max}]</td>` +
    `<td><button data-set="${p.name}"${viewer.config?.read_only ? ' disabled title="read-only viewer"' : ''}>set</button></td></tr>`).join('');
  $('gains').innerHTML = `<table>${rows}</table>`;
  for (const b of $('gains').querySelectorAll('button[data-set]')) {
    b.onclick = () => setGain(b.dataset.set, $('gains').querySelector(`input[data-name="${b.dataset.set}"]`).value);
  }
}
// The value is sent as comanctl sends it (number, or true/false); the daemon validates it.
async function setGain(name, text) {
  const t = text.trim();
  const value = t === 'true' ? true : t === 'false' ? false : Number(t);
  if (typeof value === 'number' && !Number.isFinite(value)) {
    $('gain_reply').textContent = `gains set: value of '${name}' must be a number or true/false, got '${t}'`;
    $('gain_reply').className = 'bad';
    return null;
  }
  const r = await conn.request('gains_set', { values: { [name]: value } });
  viewer.lastGainReply = reply($('gain_reply'), r, `gains set ${name}`);
  return r;
}
viewer.setGain = setGain;
viewer.listGains = () => listGains();
$('gains_refresh').onclick = listGains;

// Bus loads: measured ones arrive with every state ("buses", from the master's traffic counters),
// the plan's worst case comes with config.json.
let busPlan = [];
function showBuses(measured) {
  const byName = new Map((measured ?? []).map((b) => [b.name, b]));
  $('buses').innerHTML = '<tr><td>bus</td><td>nodes</td><td>load %</td><td>frames/s</td><td>errors</td><td>state</td><td>plan peak / avg %</td></tr>' +
    busPlan.map((p) => {
      const b = byName.get(p.name);
      return `<tr><td>${p.name}</td><td>${p.nodes}</td><td class="bus_load">${b ? fmt(b.load_percent, 1) : '-'}</td>` +
        `<td>${b ? b.frames_per_s : '-'}</td><td>${b ? b.errors : '-'}</td><td>${b ? b.state : '-'}</td>` +
        `<td>${fmt(p.peak_load_percent, 1)} / ${fmt(p.average_load_percent, 1)}</td></tr>`;
    }).join('');
}

// ---- replay (coman-view) ----
const replay = { enabled: false, dragging: false, lastTime: null };
viewer.replay = replay;
function setupReplay(cfg) {
  replay.enabled = true;
  $('replay').hidden = false;
  $('replay_files').textContent = `${cfg.replay.files.join(', ')} (${cfg.replay.records} records, started ${cfg.replay.start_utc || '?'})`;
  const slider = $('replay_slider');
  slider.min = cfg.replay.start_s;
  slider.max = cfg.replay.end_s;
  slider.step = 'any';  // no rounding of the seek time
  slider.oninput = () => { replay.dragging = true; };
  slider.onchange = async () => { await conn.request('replay_seek', { time_s: Number(slider.value) }); replay.dragging = false; };
  $('replay_play').onclick = () => conn.request(viewer.state?.replay?.playing ? 'replay_pause' : 'replay_play',
    viewer.state?.replay?.playing ? {} : { speed: Number($('replay_speed').value) });
  $('replay_speed').onchange = () => { if (viewer.state?.replay?.playing) conn.request('replay_play', { speed: Number($('replay_speed').value) }); };
  // No robot to command in a replay.
  for (const id of ['reset', 'stop', 'walk', 'estop', 'gains_refresh']) $(id).disabled = true;
  $('estop').title = 'replay: no robot to stop';
  $('controls').hidden = true;
}
function showReplay(r) {
  if (!r) return;
  if (!replay.dragging) $('replay_slider').value = r.time_s;
  $('replay_play').textContent = r.playing ? 'pause' : 'play';
  $('replay_time').textContent = `${fmt(r.time_s - r.start_s, 2)} / ${fmt(r.end_s - r.start_s, 2)} s${r.playing ? ` at ×${r.speed}` : ' (paused)'}`;
}
viewer.seek = (t) => conn.request('replay_seek', { time_s: t });

// ---- messages ----
// The handlers only store what arrived; drawing runs at most at the display's pace (a slow
// machine renders fewer frames but never falls behind the stream).
let pendingScene = null;
let pendingState = null;
const perf = { render_ms: 0, message_ms: 0, frames: 0 };
viewer.perf = perf;
function onMessage(topic, m) {
  const t0 = performance.now();
  handleMessage(topic, m);
  perf.message_ms = 0.95 * perf.message_ms + 0.05 * (performance.now() - t0);
}
function handleMessage(topic, m) {
  if (topic === '/comand/state') {
    viewer.stateCount += 1;
    // [received, sent] Unix times (s) of the last messages: the rate they were sent at, how late.
    viewer.stateLog.push([Date.now() / 1000, m.sent_unix_s]);
    if (viewer.stateLog.length > 400) viewer.stateLog.shift();
    viewer.stateTimes.push(performance.now());
    if (viewer.stateTimes.length > 100) viewer.stateTimes.shift();
    if (viewer.frozen) return;
    // Time going back (a replay's seek, a restarted daemon): the trails and plots start over.
    if (viewer.state && m.time_s < viewer.state.time_s) {
      trails.swing.length = 0; trails.com.length = 0;
      series.t.length = 0;
      for (const p of plots) for (const a of p.data) a.length = 0;
    }
    viewer.state = m;
    pendingState = m;
    if (viewer.robot) {
      // The camera follows the robot over the ground (the user's orbit is kept), also across a
      // replay's seek.
      const dx = m.base_pos[0] - viewer.robot.position.x, dy = m.base_pos[1] - viewer.robot.position.y;
      if (viewer.follow !== false && Number.isFinite(dx + dy)) {
        camera.position.x += dx; camera.position.y += dy;
        orbit.target.x += dx; orbit.target.y += dy;
      }
      applyPose(viewer.robot, m.base_pos, m.base_quat_wxyz, m.joints.names, m.joints.q);
    }
    // The simulator's ground truth, posed from the same message (the ghost matches the state).
    if (viewer.truth && m.truth) {
      viewer.truth.visible = true;
      applyPose(viewer.truth, m.truth.base_pos, m.truth.base_quat_wxyz, m.joints.names, m.truth.q);
    }
    if (m.gait_phase === 'single_support') {
      trails.swing.push(m.swing_ref);
      if (trails.swing.length > 400) trails.swing.shift();
    }
    trails.com.push([m.com[0], m.com[1], Math.min(m.foot_l[2], m.foot_r[2]) + 0.002]);
    if (trails.com.length > 1500) trails.com.shift();
    recordSeries(m);
  } else if (topic === '/tf' || topic === '/truth/tf') {
    if (viewer.frozen) return;
    const links = {};
    for (const t of m.transforms) {
      links[t.child_frame_id.replace(/^truth\//, '')] = [t.translation.x, t.translation.y, t.translation.z, t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w];
    }
    const time = m.transforms.length ? m.transforms[0].timestamp.sec + m.transforms[0].timestamp.nsec * 1e-9 : 0;
    const map = topic === '/tf' ? viewer.tf : viewer.truthTf;
    map.set(time.toFixed(6), links);
    if (map.size > 20) map.delete(map.keys().next().value);
  } else if (topic === '/scene') {
    if (viewer.frozen) return;
    pendingScene = m;
  }
}

async function main() {
  const cfg = await (await fetch('config.json')).json();
  $('run_id').textContent = cfg.run_id;
  $('ro').textContent = cfg.read_only ? '(read-only)' : '';
  if (cfg.read_only) for (const id of ['reset', 'stop', 'walk']) $(id).disabled = true;
  viewer.config = cfg;
  busPlan = cfg.buses ?? [];
  showBuses([]);
  viewer.terrain = await loadTerrain();
  await loadRobot();
  addPlot(['com[0]', 'com_ref[0]']);
  addPlot(['com[1]', 'com_ref[1]']);
  addPlot(['timing_us.cycle', 'timing_us.wbc']);
  conn = new FoxgloveConnection(wsUrl, {
    onMessage,
    // /tf (every link's pose, as Foxglove's 3D panel uses it) only on demand: the page poses the
    // robot from the state's joint angles; viewer.subscribe('/tf') adds it (the FK test).
    topics: ['/comand/state', '/scene'],
    onOpen: () => { viewer.connected = true; $('conn').textContent = 'connected'; $('conn').className = 'good'; if (!replay.enabled) listGains(); },
    onClose: () => { viewer.connected = false; $('conn').textContent = 'disconnected'; $('conn').className = 'bad'; },
  });
  viewer.conn = conn;
  viewer.subscribe = (topic) => conn.subscribe(topic);
  if (cfg.mode === 'replay') setupReplay(cfg);
  setInterval(() => {
    if (viewer.frozen) return;
    drawTrail('swing_trail', trails.swing, 0x33ffff);
    drawTrail('com_trail', trails.com, 0xe020e0);
    redrawPlots();
  }, 100);
}

// Frame cap (?fps=N, default 30), lowered while a frame takes long to render (software rendering):
// drawing may use at most a third of the main thread, so the stream is always read in time.
const maxFps = Number(query.get('fps') ?? 30);
let lastPanel = 0;
let lastFrame = 0;
function animate(now) {
  requestAnimationFrame(animate);
  if (now - lastFrame < Math.max(1000 / maxFps, 3 * perf.render_ms)) return;
  lastFrame = now;
  pollGamepad();
  if (pendingScene) {
    for (const e of pendingScene.entities) drawEntity(e);
    pendingScene = null;
  }
  const m = pendingState;
  if (m && now - lastPanel > 100) {
    lastPanel = now;
    showState(m);
    if (m.buses) showBuses(m.buses);
    showReplay(m.replay);
  }
  pendingState = null;
  orbit.update();
  const t0 = performance.now();
  renderer.render(scene, camera);
  perf.render_ms = 0.9 * perf.render_ms + 0.1 * (performance.now() - t0);
  perf.frames += 1;
}
requestAnimationFrame(animate);
main().then(() => { viewer.ready = true; }, (e) => { viewer.error = String(e); console.error(e); });
