// Browser test of mesh visuals (docs/viewer.md "Meshes"): comand on the simulator with a robot
// whose URDF visuals are meshes, the page in headless Debian chromium (playwright-core over the
// DevTools protocol).
//   node web/tests/mesh_test.mjs BIN_DIR SOURCE_DIR WORK_DIR
// The robot is a copy of tests/data/robots/coman_zoo (its URDF root is base_link, not the
// floating-base link Waist) whose visuals of six links are replaced by meshes: the zoo's binary
// STL shank and foot, and the test meshes of tests/web/meshes (an ASCII STL with a non-uniform
// scale, a Collada pyramid, an OBJ wedge in millimetres with scale 0.001), with rotated origins;
// LFoot's mesh does not exist.
// Asserts: every mesh is loaded with the file's vertex count; its vertices, as drawn, lie where the
// daemon's forward kinematics puts the link (world-space bounding box and centroid of the file's
// vertices through the link's /tf pose, the visual's origin and scale, within 0.1 mm); drawn alone
// it covers pixels of the 3D view, its centroid among them; the missing mesh shows a warning
// naming the link, the file and the HTTP status, and the rest of the page works (state updates,
// every other visual drawn, no page errors). Then the gamepad's estop button (Gamepad API). Then
// coman-view replays the run over a 15 degree slope: the drawn ground equals the slope.
import fs from 'node:fs';
import path from 'node:path';
import { chromium } from 'playwright-core';
import { spawn } from 'node:child_process';
import { Daemon, check, fail, relaxDeadlines } from './daemon.mjs';

const [bin, src, work] = process.argv.slice(2).map((p) => path.resolve(p));
const chromiumPath = process.env.CHROMIUM ?? '/usr/bin/chromium';
if (!fs.existsSync(chromiumPath)) {
  console.log(`SKIP: ${chromiumPath} not installed (scripts/install-deps.sh installs chromium)`);
  process.exit(77);
}

// The mesh visuals of the test robot: link, file (in the copy's meshes/), origin, scale.
const visuals = [
  { link: 'RLowLeg', file: 'shank.stl', xyz: [0, 0, -0.09], rpy: [0, 0, 0], scale: [1, 1, 1] },
  { link: 'RFoot', file: 'foot.stl', xyz: [0.03, 0, -0.07], rpy: [0, 0, 0], scale: [1, 1, 1] },
  { link: 'Head', file: 'probe_tetra.stl', xyz: [0.01, -0.02, 0.03], rpy: [0.1, 0.2, 0.3], scale: [1.5, 1, 2] },
  { link: 'Waist', file: 'probe_pyramid.dae', xyz: [-0.02, 0.01, 0.11], rpy: [0.3, -0.2, 0.5], scale: [1, 1, 1] },
  { link: 'LForearm', file: 'probe_wedge.obj', xyz: [0.01, 0, -0.05], rpy: [0, 1.2, 0.4], scale: [0.001, 0.001, 0.001] },
  { link: 'LFoot', file: 'missing_foot.stl', xyz: [0.03, 0, -0.07], rpy: [0, 0, 0], scale: [1, 1, 1], missing: true },
];

// ---- the files' triangles, read here independently of three.js ----
function stlTriangles(buf) {
  const n = buf.length >= 84 ? buf.readUInt32LE(80) : -1;
  if (buf.length === 84 + 50 * n) {  // binary
    const v = [];
    for (let t = 0; t < n; t += 1) {
      for (let k = 0; k < 3; k += 1) {
        const o = 84 + 50 * t + 12 + 12 * k;
        v.push([buf.readFloatLE(o), buf.readFloatLE(o + 4), buf.readFloatLE(o + 8)]);
      }
    }
    return v;
  }
  return [...buf.toString('utf8').matchAll(/vertex\s+(\S+)\s+(\S+)\s+(\S+)/g)].map((m) => [+m[1], +m[2], +m[3]]);
}
function objTriangles(text) {
  const vs = [], out = [];
  for (const line of text.split('\n')) {
    const w = line.trim().split(/\s+/);
    if (w[0] === 'v') vs.push(w.slice(1, 4).map(Number));
    if (w[0] === 'f') {
      const idx = w.slice(1).map((x) => vs[parseInt(x, 10) - 1]);
      for (let i = 1; i + 1 < idx.length; i += 1) out.push(idx[0], idx[i], idx[i + 1]);  // a fan
    }
  }
  return out;
}
function daeTriangles(text) {
  const f = text.match(/<float_array[^>]*>([^<]*)</)[1].trim().split(/\s+/).map(Number);
  const p = text.match(/<p>([^<]*)<\/p>/)[1].trim().split(/\s+/).map(Number);
  return p.map((i) => [f[3 * i], f[3 * i + 1], f[3 * i + 2]]);
}
function meshVertices(file) {
  const buf = fs.readFileSync(file);
  if (file.endsWith('.stl')) return stlTriangles(buf);
  if (file.endsWith('.obj')) return objTriangles(buf.toString('utf8'));
  return daeTriangles(buf.toString('utf8'));
}

// ---- rigid transforms (URDF rpy: R = Rz(y) Ry(p) Rx(r)) ----
function rpyMatrix([r, p, y]) {
  const [cr, sr, cp, sp, cy, sy] = [Math.cos(r), Math.sin(r), Math.cos(p), Math.sin(p), Math.cos(y), Math.sin(y)];
  return [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], [-sp, cp * sr, cp * cr]];
}
function quatMatrix([x, y, z, w]) {
  return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]];
}
const mul = (R, v) => R.map((row) => row[0] * v[0] + row[1] * v[1] + row[2] * v[2]);
const add = (a, b) => a.map((x, i) => x + b[i]);

// ---- the robot ----
function writeMeshRobot(srcDir, workDir) {
  const zoo = path.join(workDir, 'zoo');
  fs.cpSync(path.join(srcDir, 'tests/data/robots/coman_zoo'), zoo, { recursive: true });
  for (const f of fs.readdirSync(path.join(srcDir, 'tests/web/meshes'))) {
    fs.copyFileSync(path.join(srcDir, 'tests/web/meshes', f), path.join(zoo, 'meshes', f));
  }
  const urdfFile = path.join(zoo, 'coman_zoo.urdf');
  let urdf = fs.readFileSync(urdfFile, 'utf8');
  for (const v of visuals) {
    const start = urdf.indexOf(`<link name="${v.link}">`);
    const end = urdf.indexOf('</link>', start);
    if (start < 0 || end < 0) fail(`${v.link} is not a link of the zoo URDF`);
    const block = urdf.slice(start, end);
    const visual = `<visual>\n      <origin xyz="${v.xyz.join(' ')}" rpy="${v.rpy.join(' ')}" />\n      <geometry>\n` +
      `        <mesh filename="package://coman_zoo/meshes/${v.file}" scale="${v.scale.join(' ')}" />\n      </geometry>\n` +
      '      <material name="comand_probe"><color rgba="0.9 0.5 0.2 1" /></material>\n    </visual>\n  ';
    const replaced = /<visual>[\s\S]*?<\/visual>\s*/.test(block) ? block.replace(/<visual>[\s\S]*?<\/visual>\s*/, visual) : `${block}  ${visual}`;
    urdf = urdf.slice(0, start) + replaced + urdf.slice(end);
  }
  fs.writeFileSync(urdfFile, urdf);
  // The zoo's daemon configuration, runnable from here, with the live view on a free port.
  const cfgDir = path.join(zoo, 'comand');
  let text = fs.readFileSync(path.join(cfgDir, 'sim.yaml'), 'utf8');
  text = text.replace(/^bus_plan: .*$/m, `bus_plan: ${path.join(srcDir, 'config/hal/coman_sim.yaml')}`);
  text = relaxDeadlines(text);
  // Read-only (observers): the page may only look, and estop.
  text += `viewer: {enabled: true, address: 127.0.0.1, port: 8765, read_only: true, web_root: ${path.join(srcDir, 'web')}}\n`;
  const file = path.join(cfgDir, 'sim.yaml');
  fs.writeFileSync(file, text);
  return file;
}

// The replay (coman-view) of this run's telemetry over a slope (a scenario's terrain): the ground
// drawn equals the slope's plane, flat before its start line.
async function slopePhase(browser, errors, missingUrl) {
  const scenario = path.join(src, 'config/scenarios/slope_15deg.yaml');
  viewProc = spawn(path.join(bin, 'coman-view'), [daemon.telemetry, '--config', daemon.config, '--port', '0', '--paused', '--scenario', scenario],
    { stdio: ['ignore', 'pipe', 'pipe'] });
  let out = '';
  const url = await new Promise((resolve, reject) => {
    viewProc.stdout.on('data', (d) => { out += d; const m = out.match(/serving (http:\/\/[0-9.]+:\d+\/)/); if (m) resolve(m[1]); });
    viewProc.stderr.on('data', (d) => { out += d; });
    viewProc.on('exit', (c) => reject(new Error(`coman-view exited (${c}): ${out}`)));
  });
  const page = await browser.newPage({ viewport: { width: 1000, height: 700 } });
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error' && !(m.location().url ?? '').endsWith(missingUrl)) errors.push(m.text()); });
  await page.goto(`${url}?aa=0`);
  await page.waitForFunction(() => window.comandViewer?.connected && window.comandViewer.ready && window.comandViewer.state?.replay,
    null, { timeout: 60000 }).catch(() => fail(`replay page did not connect: ${errors.join('; ')}`));
  const t = await (await fetch(`${url}terrain.json`)).json();
  check(t.kind === 'slope' && t.angle_deg === 15 && t.start_m === 0.4, `terrain of ${path.basename(scenario)}: ${JSON.stringify(t)}`);
  const a = (t.angle_deg * Math.PI) / 180, d = (t.direction_deg * Math.PI) / 180;
  const probes = [[0.1, 0.3], [0.39, -1.0], [0.41, 0.5], [1.0, 0.0], [2.5, -2.0]].map(([x, y]) => {
    const u = x * Math.cos(d) + y * Math.sin(d);
    return { x, y, h: u < t.start_m ? 0 : Math.tan(a) * (u - t.start_m) };
  });
  const drawn = await page.evaluate((ps) => ps.map((p) => window.comandViewer.groundHeight(p.x, p.y)), probes);
  const worst = Math.max(...probes.map((p, k) => Math.abs(drawn[k] - p.h)));
  check(drawn.every((h) => h !== null) && worst < 1e-4 && probes.at(-1).h > 0.5,
    `the drawn slope equals the terrain: ${probes.length} probes (heights ${probes.map((p) => p.h.toFixed(3)).join(', ')} m), worst ${(worst * 1e3).toFixed(4)} mm`);
  check(errors.length === 0, `no page errors in the replay (${errors.join('; ')})`);
  await page.close();
}

let viewProc = null;
const daemon = new Daemon(bin, src, work, writeMeshRobot);
let browser;
try {
  const url = await daemon.start();
  console.log(`comand serves ${url} (robot ${path.join(work, 'zoo')})`);
  const urdf = fs.readFileSync(path.join(work, 'zoo/coman_zoo.urdf'), 'utf8');
  const meshVisuals = (urdf.match(/<visual>\s*<origin[^>]*>\s*<geometry>\s*<mesh/g) ?? []).length;
  check(meshVisuals === visuals.length, `the test robot's URDF has ${meshVisuals} mesh visuals`);

  browser = await chromium.launch({
    executablePath: chromiumPath,
    args: ['--no-sandbox', '--use-gl=angle', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist'],
  });
  const page = await browser.newPage({ viewport: { width: 1200, height: 800 } });
  const errors = [], warnings = [];
  const missingUrl = `/mesh/package/coman_zoo/meshes/${visuals.find((v) => v.missing).file}`;
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => {
    // The browser's own line for the missing file's 404 is expected; nothing else.
    if (m.type() === 'error' && !(m.location().url ?? '').endsWith(missingUrl)) errors.push(m.text());
    if (m.type() === 'warning') warnings.push(m.text());
  });
  await page.addInitScript(() => { window.testPad = null; navigator.getGamepads = () => [window.testPad]; });
  await page.goto(`${url}?aa=0`);
  await page.waitForFunction(() => window.comandViewer?.connected && window.comandViewer.state && window.comandViewer.ready &&
    window.comandViewer.meshesSettled, null, { timeout: 60000 }).catch(() => fail(`page did not load: ${errors.join('; ')}`));
  check(true, 'the page connects, receives state and has loaded the meshes');

  // The missing mesh: a warning naming the link, the file and why, on the page and in the console.
  const shown = await page.evaluate(() => ({ list: window.comandViewer.meshWarnings, hidden: document.getElementById('warnings').hidden,
    text: document.getElementById('warnings').textContent }));
  const miss = visuals.find((v) => v.missing);
  check(shown.list.length === 1 && shown.list[0].link === miss.link && shown.list[0].file === `package://coman_zoo/meshes/${miss.file}` &&
    /404/.test(shown.list[0].reason), `one mesh warning: ${JSON.stringify(shown.list)}`);
  check(!shown.hidden && shown.text.includes(`link ${miss.link}`) && shown.text.includes(miss.file) && /404/.test(shown.text),
    `the page shows it: "${shown.text}"`);
  check(warnings.some((w) => w.includes(`link ${miss.link}`) && w.includes(miss.file)), 'and logs it on the console');

  // Every visual (the zoo's 31) is a visual of the page.
  const total = (urdf.match(/<visual>/g) ?? []).length;
  check(await page.evaluate(() => window.comandViewer.visualMeshes) === total, `${total} URDF visuals in the page`);

  // Loaded meshes against the daemon's forward kinematics of the same record.
  await page.evaluate(() => { window.comandViewer.subscribe('/tf'); window.comandViewer.subscribe('/truth/tf'); });
  await page.waitForFunction(() => window.comandViewer.tf.size > 3 && window.comandViewer.truthTf.size > 3, null, { timeout: 20000 });
  const drawn = await page.evaluate(async () => {
    const v = window.comandViewer;
    for (let i = 0; i < 500; i += 1) {
      v.frozen = true;
      const tf = v.tf.get(v.state.time_s.toFixed(6)), truthTf = v.truthTf.get(v.state.time_s.toFixed(6));
      if (tf && truthTf) {
        const out = { tf, truthTf, meshes: v.meshVisuals(), time: v.state.time_s, links: v.linkPositions(),
          truth: v.linkPositions('truth'), truthVisible: v.truth.visible, truthMeshes: 0 };
        v.truth.traverse((o) => { if (o.isMesh && o.material.opacity < 1) out.truthMeshes += 1; });
        v.frozen = false;
        return out;
      }
      v.frozen = false;
      await new Promise((r) => setTimeout(r, 20));
    }
    return null;
  });
  check(drawn !== null, `a transform message matches a state message (t = ${drawn?.time} s)`);
  // The URDF root (base_link) is placed so that the base link Waist is at the state's pose: every
  // link where the daemon's kinematics puts it.
  let worstLink = 0, worstName = '';
  for (const [name, p] of Object.entries(drawn.links)) {
    const q = drawn.tf[name];
    const d = q ? Math.hypot(p[0] - q[0], p[1] - q[1], p[2] - q[2]) : 0;
    if (d > worstLink) { worstLink = d; worstName = name; }
  }
  check(Object.keys(drawn.links).filter((n) => drawn.tf[n]).length >= 30 && worstLink < 1e-3,
    `link positions equal the forward kinematics (worst ${(worstLink * 1e3).toFixed(4)} mm, ${worstName})`);
  // The simulator's ground truth beside the estimate: the ghost's links where the daemon's
  // kinematics of the true configuration (/truth/tf) puts them.
  let worstTruth = 0, apart = 0;
  for (const [name, p] of Object.entries(drawn.truth)) {
    const q = drawn.truthTf[name], e = drawn.links[name];
    if (q) worstTruth = Math.max(worstTruth, Math.hypot(p[0] - q[0], p[1] - q[1], p[2] - q[2]));
    if (e) apart = Math.max(apart, Math.hypot(p[0] - e[0], p[1] - e[1], p[2] - e[2]));
  }
  check(drawn.truthVisible && drawn.truthMeshes >= 30 && Object.keys(drawn.truth).filter((n) => drawn.truthTf[n]).length >= 30 && worstTruth < 1e-3,
    `the ground-truth ghost (${drawn.truthMeshes} translucent meshes) equals /truth/tf: worst ${(worstTruth * 1e3).toFixed(4)} mm (estimate and truth up to ${(apart * 1e3).toFixed(1)} mm apart)`);
  for (const v of visuals.filter((x) => !x.missing)) {
    const m = drawn.meshes.find((x) => x.link === v.link);
    const verts = meshVertices(path.join(work, 'zoo/meshes', v.file));
    const T = drawn.tf[v.link];
    if (!m || !T) fail(`${v.link}: no drawn mesh (${!!m}) or no transform (${!!T})`);
    const R = quatMatrix(T.slice(3, 7)), Ro = rpyMatrix(v.rpy);
    const world = verts.map((p) => add(T.slice(0, 3), mul(R, add(v.xyz, mul(Ro, p.map((c, k) => c * v.scale[k]))))));
    const min = [0, 1, 2].map((k) => Math.min(...world.map((p) => p[k])));
    const max = [0, 1, 2].map((k) => Math.max(...world.map((p) => p[k])));
    const centroid = [0, 1, 2].map((k) => world.reduce((s, p) => s + p[k], 0) / world.length);
    const d = Math.max(...[0, 1, 2].flatMap((k) => [Math.abs(min[k] - m.min[k]), Math.abs(max[k] - m.max[k]), Math.abs(centroid[k] - m.centroid[k])]));
    const size = Math.hypot(...[0, 1, 2].map((k) => max[k] - min[k]));
    check(m.vertices === verts.length && d < 1e-4 && size > 0.02,
      `${v.link}: ${v.file} drawn with ${m.vertices} vertices (file: ${verts.length}), at the link's pose: bounds and centroid within ${(d * 1e3).toFixed(4)} mm (size ${(size * 100).toFixed(1)} cm)`);
    const px = await page.evaluate((link) => window.comandViewer.drawnPixels(link), v.link);
    check(px.lit > 0 && px.centre, `${v.link}: drawn alone it covers ${px.lit} pixels, its centroid among them`);
  }
  const missing = drawn.meshes.find((x) => x.link === miss.link);
  check(missing && missing.vertices === 0, `${miss.link}: nothing drawn for the missing mesh`);

  // The page goes on: state updates after the warning.
  const c0 = await page.evaluate(() => window.comandViewer.state.cycle);
  await page.waitForFunction((c) => window.comandViewer.state.cycle > c, c0, { timeout: 20000 });
  check(true, 'state values update');
  await page.screenshot({ path: path.join(work, 'meshes.png') });

  // Read-only: the page shows it, its commands are disabled (gains too) and the daemon refuses
  // them anyway; estop stays.
  await page.waitForSelector('#gains button[data-set]', { timeout: 30000 });
  const ro = await page.evaluate(async () => ({
    label: document.getElementById('ro').textContent,
    disabled: ['reset', 'stop', 'walk'].every((id) => document.getElementById(id).disabled),
    gains: [...document.querySelectorAll('#gains button[data-set]')].every((b) => b.disabled),
    estop: !document.getElementById('estop').disabled,
    walk: await window.comandViewer.send('walk', { vx: 0.1, vy: 0, wz: 0 }),
    reply: document.getElementById('reply').textContent,
  }));
  check(ro.label.includes('read-only') && ro.disabled && ro.gains && ro.estop && ro.walk?.error?.code === 'permission_denied' &&
    ro.reply.includes('read-only'), `read-only: commands and gains disabled, estop enabled, walk refused: "${ro.reply}"`);

  // The gamepad's button 1 is an estop (Gamepad API, polled every drawn frame), also read-only.
  await page.evaluate(() => { window.testPad = { axes: [0, 0, 0, 0], buttons: [{ pressed: false }, { pressed: true }] }; });
  await daemon.waitState((s) => s === 'estop', 'estop from the gamepad');
  check(true, 'the gamepad\'s button 1 puts the read-only page\'s daemon in estop');
  check(errors.length === 0, `no page errors (${errors.join('; ')})`);
  await page.close();
  await daemon.stop();
  await slopePhase(browser, errors, missingUrl);
} catch (e) {
  if (!process.exitCode) process.exitCode = 1;
  console.error(e);
  console.error(daemon.log.split('\n').slice(-30).join('\n'));
} finally {
  if (viewProc && viewProc.exitCode === null) viewProc.kill('SIGTERM');
  if (browser) await browser.close();
  const code = await daemon.stop();
  console.log(`comand exited with ${code}`);
}
const failed = process.exitCode ? 1 : 0;
console.log(`${failed ? 0 : 1} passed, ${failed} failed`);
