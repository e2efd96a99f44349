// Browser test of the live view (docs/viewer.md): comand on the simulated COMAN, the page in
// headless Debian chromium driven over the DevTools protocol (playwright-core).
//   node web/tests/browser_test.mjs BIN_DIR SOURCE_DIR WORK_DIR
// Asserts: the page connects; every URDF <visual> is drawn; the picture is not blank; link poses
// in the page equal the daemon's forward kinematics within 1 mm; state messages keep arriving and
// updates; walking draws the footstep plan; an out-of-range gain typed into the panel is refused
// with comanctl's message; the page's estop puts the daemon in estop; live bus loads are shown.
// Then the replay (coman-view) of that walk's telemetry over the rough terrain of a scenario, in
// the same browser: the height field drawn equals /terrain.json, a seek with the slider shows the
// logged pose of that time, play advances and pause holds, robot commands are refused.
// Leaves WORK_DIR/telemetry
// (a walk) and WORK_DIR/viewer.png for the coman-plot test and the docs.
import fs from 'node:fs';
import path from 'node:path';
import { chromium } from 'playwright-core';
import { spawn } from 'node:child_process';
import { Daemon, check, fail } from './daemon.mjs';

const [bin, src, work] = process.argv.slice(2);
const chromiumPath = process.env.CHROMIUM ?? '/usr/bin/chromium';
if (!fs.existsSync(chromiumPath)) {
  console.log(`SKIP: ${chromiumPath} not installed (scripts/install-deps.sh installs chromium)`);
  process.exit(77);
}

const daemon = new Daemon(bin, src, work);
let viewProc = null;

// The telemetry CSV as rows of numbers by column name.
function readLog(file) {
  const [head, ...lines] = fs.readFileSync(file, 'utf8').trim().split('\n');
  const cols = head.split(',');
  return lines.map((l) => { const v = l.split(',').map(Number); return Object.fromEntries(cols.map((c, i) => [c, v[i]])); });
}

async function replayPhase(browser) {
  const log = path.join(work, 'telemetry');
  const rows = readLog(path.join(log, 'comand.csv'));
  const scenario = path.join(src, 'config/scenarios/rough_terrain.yaml');
  viewProc = spawn(path.join(bin, 'coman-view'), [log, '--config', daemon.config, '--port', '0', '--paused', '--scenario', scenario],
    { stdio: ['ignore', 'pipe', 'pipe'] });
  let out = '';
  const url = await new Promise((resolve, reject) => {
    viewProc.stdout.on('data', (d) => { out += d; const m = out.match(/serving (http:\/\/[0-9.]+:\d+\/)/); if (m) resolve(m[1]); });
    viewProc.stderr.on('data', (d) => { out += d; });
    viewProc.on('exit', (c) => reject(new Error(`coman-view exited (${c}): ${out}`)));
  });
  check(true, `coman-view serves ${url} (${out.trim()})`);
  const page = await browser.newPage({ viewport: { width: 1200, height: 800 } });
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  await page.goto(`${url}?aa=0`);
  await page.waitForFunction(() => window.comandViewer?.connected && window.comandViewer.state?.replay && window.comandViewer.ready,
    null, { timeout: 30000 }).catch(() => fail(`replay page did not connect: ${errors.join('; ')}`));
  check(await page.isVisible('#replay_slider'), 'the replay bar is shown');

  // The terrain: the drawn height field (a ray down onto the mesh) equals the served samples.
  const terrain = await (await fetch(`${url}terrain.json`)).json();
  check(terrain.kind === 'rough', `terrain of ${path.basename(scenario)}: ${terrain.kind} ${terrain.nx} x ${terrain.ny}`);
  const probes = [];
  for (const [i, j] of [[10, 17], [terrain.nx >> 1, terrain.ny >> 2], [terrain.nx - 20, terrain.ny - 9], [123, 77]]) {
    probes.push({ x: terrain.x0 + i * terrain.resolution_m, y: terrain.y0 + j * terrain.resolution_m, h: terrain.heights[j * terrain.nx + i] });
  }
  // And inside a triangle: Bullet's split, u + v <= 1 -> h(i,j) + u (h(i+1,j) - h(i,j)) + v (h(i,j+1) - h(i,j)).
  { const i = 200, j = 150, u = 0.3, v = 0.5, H = (a, b) => terrain.heights[b * terrain.nx + a];
    probes.push({ x: terrain.x0 + (i + u) * terrain.resolution_m, y: terrain.y0 + (j + v) * terrain.resolution_m,
      h: H(i, j) + u * (H(i + 1, j) - H(i, j)) + v * (H(i, j + 1) - H(i, j)) }); }
  const drawn = await page.evaluate((ps) => ps.map((p) => window.comandViewer.groundHeight(p.x, p.y)), probes);
  const worstH = Math.max(...probes.map((p, k) => Math.abs(drawn[k] - p.h)));
  check(drawn.every((h) => h !== null) && worstH < 1e-4 && Math.max(...probes.map((p) => Math.abs(p.h))) > 1e-3,
    `the drawn height field equals the terrain: ${probes.length} probes, worst ${(worstH * 1e3).toFixed(4)} mm`);

  // Seek with the slider: the page shows the logged pose of that time.
  // Halfway between two records: the earlier one is shown (the last at or before the time).
  const k = Math.floor(rows.length * 0.6), target = rows[k], seekTo = (rows[k].time_s + rows[k + 1].time_s) / 2;
  await page.evaluate((t) => { const s = document.getElementById('replay_slider'); s.value = t; s.dispatchEvent(new Event('input')); s.dispatchEvent(new Event('change')); }, seekTo);
  await page.waitForFunction((c) => window.comandViewer.state.cycle === c, target.cycle, { timeout: 10000 })
    .catch(() => fail(`seek to t = ${seekTo} s never showed cycle ${target.cycle}`));
  const shown = await page.evaluate(() => { const v = window.comandViewer; return { base: [v.robot.position.x, v.robot.position.y, v.robot.position.z],
    q: v.state.joints.names.map((n) => v.robot.joints[n].angle), names: v.state.joints.names }; });
  const dq = Math.max(...shown.names.map((n, k) => Math.abs(shown.q[k] - target[`q_${n}`])));
  const db = Math.hypot(shown.base[0] - target.base_x, shown.base[1] - target.base_y, shown.base[2] - target.base_z);
  check(dq < 1e-6 && db < 1e-6, `seek: the page shows the log's record at t = ${target.time_s} s (cycle ${target.cycle}): joints within ${dq.toExponential(1)} rad, base within ${db.toExponential(1)} m`);

  // Play advances the replay; pause holds it.
  await page.click('#replay_play');
  await page.waitForFunction((t) => window.comandViewer.state.replay.playing && window.comandViewer.state.time_s > t + 0.5, target.time_s, { timeout: 20000 })
    .catch(() => fail('play did not advance the replay'));
  check(true, 'play advances the replay');
  await page.click('#replay_play');
  await page.waitForFunction(() => window.comandViewer.state.replay.playing === false, null, { timeout: 10000 });
  const held = await page.evaluate(() => window.comandViewer.state.time_s);
  // Ten more state messages arrive while paused; the time stays.
  const last = await page.evaluate(() => window.comandViewer.stateTimes.at(-1));
  await page.waitForFunction((t) => window.comandViewer.stateTimes.filter((x) => x > t).length >= 10, last, { timeout: 10000 });
  check(await page.evaluate(() => window.comandViewer.state.time_s) === held, `pause holds the replay at t = ${held} s`);

  // No robot behind a replay: commands are refused with a reason.
  const walk = await page.evaluate(() => window.comandViewer.conn.request('walk', { vx: 0.1, vy: 0, wz: 0 }));
  check(!walk.ok && walk.error.code === 'wrong_state' && /replay of a recorded log/.test(walk.error.message), `walk refused in a replay: ${walk.error?.message}`);
  await page.screenshot({ path: path.join(work, 'replay.png') });
  check(errors.length === 0, `no page errors in the replay (${errors.join('; ')})`);
  await page.close();
}
let browser;
try {
  const url = await daemon.start();
  console.log(`comand serves ${url}`);
  await daemon.waitState((s) => s === 'standing', 'standing');

  browser = await chromium.launch({
    executablePath: chromiumPath,
    args: ['--no-sandbox', '--use-gl=angle', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist'],
  });
  const page = await browser.newPage({ viewport: { width: 1200, height: 800 } });
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  // A gamepad for the Gamepad API: window.testPad (null: none connected) is what the page polls.
  await page.addInitScript(() => { window.testPad = null; navigator.getGamepads = () => [window.testPad]; });
  // Software rendering (swiftshader): no multisampling, the page's frame rate adapts anyway.
  await page.goto(url + (process.env.VIEWER_QUERY ?? '?aa=0'));
  await page.waitForFunction(() => window.comandViewer?.connected && window.comandViewer.state && window.comandViewer.ready,
    null, { timeout: 30000 }).catch(() => fail(`page did not connect: ${errors.join('; ')}`));
  check(true, 'the page connects and receives state');

  // Every <visual> of the URDF is a drawn mesh.
  const urdf = fs.readFileSync(path.join(src, 'config/robots/coman/coman.urdf'), 'utf8');
  const visuals = (urdf.match(/<visual>/g) ?? []).length;
  const drawn = await page.evaluate(() => window.comandViewer.visualMeshes);
  check(visuals > 20 && drawn === visuals, `robot model drawn: ${drawn} visual meshes for ${visuals} URDF visuals`);

  // State rate: 150 messages in a row as the page received them, with the server's send times
  // (sent_unix_s, same machine clock): the rate they were sent at to this page (the server drops
  // frames for a page that does not read them in time), and how late they arrived (measured, not
  // asserted: on a heavily loaded machine the software-rendered page falls seconds behind, the
  // backlog sitting in the browser's socket buffers; docs/viewer.md). The window starts after the
  // first 100 messages (what queued while the page was loading arrives first, in a burst).
  await page.waitForFunction(() => window.comandViewer.stateCount >= 100, null, { timeout: 60000 });
  const n0 = await page.evaluate(() => window.comandViewer.stateCount);
  await page.waitForFunction((n) => window.comandViewer.stateCount >= n + 150, n0, { timeout: 30000 });
  const win = await page.evaluate((n) => window.comandViewer.stateLog.slice(-(window.comandViewer.stateCount - n)), n0);
  const rate = (win.length - 1) / (win.at(-1)[1] - win[0][1]);
  const late = Math.max(...win.map(([rx, tx]) => rx - tx));
  const pageRate = (win.length - 1) / (win.at(-1)[0] - win[0][0]);
  const stats = await (await fetch(`${url}stats.json`)).json();
  console.log(`server: ${JSON.stringify(stats)}`);
  console.log(`page: ${JSON.stringify(await page.evaluate(() => window.comandViewer.perf))}`);
  check(rate >= 30, `state arrives at ${rate.toFixed(1)} Hz in the page (>= 30; ${win.length} messages in a row, sent over ${(win.at(-1)[1] - win[0][1]).toFixed(2)} s, received over ${(win.at(-1)[0] - win[0][0]).toFixed(2)} s (${pageRate.toFixed(1)} Hz), at most ${(late * 1000).toFixed(0)} ms after being sent)`);

  // Values update.
  const c0 = await page.evaluate(() => window.comandViewer.state.cycle);
  await page.waitForFunction((c) => window.comandViewer.state.cycle > c, c0, { timeout: 10000 });
  check(true, 'state values update (cycle advances)');

  // Walk from the page: the footstep plan is drawn.
  const walk = await page.evaluate(() => window.comandViewer.send('walk', { vx: 0.2, vy: 0, wz: 0 }));
  check(walk && walk.ok, `walk accepted from the page (${JSON.stringify(walk)})`);
  await page.waitForFunction(() => {
    const v = window.comandViewer;
    return v.state.gait_phase === 'single_support' && v.state.plan.length > 0 && v.entityMeshes('footsteps') > 0;
  }, null, { timeout: 60000 }).catch(() => fail('footstep plan never drawn'));
  const steps = await page.evaluate(() => ({ plan: window.comandViewer.state.plan.length, meshes: window.comandViewer.entityMeshes('footsteps') }));
  check(steps.meshes >= 1 && steps.meshes <= 4, `footstep plan drawn: ${steps.meshes} footprints (plan has ${steps.plan})`);
  await page.waitForFunction(() => window.comandViewer.state.steps >= 4, null, { timeout: 90000 })
    .catch(() => fail('the robot did not take 4 steps'));
  // Layer 2's swing reference: the scene's swing entity and the trail of the swing foot's
  // reference over the steps, which rises above the stance foot.
  const swing = await page.evaluate(() => {
    const g = window.comandViewer.entities.get('swing_trail');
    const pos = g?.children[0]?.geometry.attributes.position;
    let zmin = Infinity, zmax = -Infinity;
    for (let i = 0; pos && i < pos.count; i += 1) { zmin = Math.min(zmin, pos.getZ(i)); zmax = Math.max(zmax, pos.getZ(i)); }
    return { entity: window.comandViewer.entities.has('swing'), points: pos?.count ?? 0, rise: zmax - zmin };
  });
  check(swing.entity && swing.points > 20 && swing.rise > 0.01, `swing trajectory drawn: ${swing.points} trail points, rising ${(swing.rise * 100).toFixed(1)} cm`);
  // The rest of /scene: soles, CoP and contact force per foot; the support polygon; CoM, its
  // ground projection and the MPC's CoM reference (with the line between CoM and projection).
  const ents = await page.evaluate(() => Object.fromEntries(['feet', 'support_polygon', 'com'].map((id) => [id, window.comandViewer.entityMeshes(id)])));
  check(ents.feet >= 3 && ents.support_polygon >= 1 && ents.com >= 4, `scene drawn: feet ${ents.feet}, support polygon ${ents.support_polygon}, CoM ${ents.com} objects`);
  // A live plot of any channel: a joint's angle added from the channel list plots the state's values.
  await page.selectOption('#channel', 'q.LKneeSag');
  await page.click('#add_plot');
  await page.waitForFunction(() => { const p = window.comandViewer.plots.at(-1); return p.keys[0] === 'q.LKneeSag' && p.u.data[1].filter((x) => x !== null).length > 10; },
    null, { timeout: 30000 });
  const plotted = await page.evaluate(() => {
    const v = window.comandViewer;
    v.frozen = true;
    const p = v.plots.at(-1);
    const out = { last: p.data[0].at(-1), q: v.state.joints.q[v.state.joints.names.indexOf('LKneeSag')], drawn: p.u.data[1].filter((x) => x !== null).length };
    v.frozen = false;
    return out;
  });
  check(plotted.last === plotted.q, `plot of q.LKneeSag: ${plotted.drawn} points drawn, the last equals the state's ${plotted.q}`);

  // The gamepad: at rest it sends nothing; the left stick forward (axis 1 = -0.5) and the right
  // stick (axis 2 = -0.5) walk at vx 0.2 m/s, wz 0.3 rad/s; back to rest it sends walk 0.
  const command = () => JSON.parse(daemon.ctl('status').out).command;
  await page.evaluate(() => { window.testPad = { axes: [0.05, -0.1, 0.1, 0], buttons: [{ pressed: false }, { pressed: false }] }; });
  // Three drawn frames (each polls the pad) later the walk command is still the page's.
  await page.evaluate(async () => { const n = window.comandViewer.perf.frames; while (window.comandViewer.perf.frames < n + 3) await new Promise((r) => setTimeout(r, 20)); });
  const rest = command();
  check(Math.abs(rest.vx - 0.2) < 1e-9 && rest.wz === 0, `a gamepad at rest (inside the dead zone) sends nothing (command ${JSON.stringify(rest)})`);
  await page.evaluate(() => { window.testPad = { axes: [0, -0.5, -0.5, 0], buttons: [{ pressed: false }, { pressed: false }] }; });
  await daemon.waitState(() => { const c = command(); return Math.abs(c.vx - 0.2) < 1e-9 && Math.abs(c.wz - 0.3) < 1e-9; }, 'the gamepad command vx 0.2, wz 0.3');
  check(true, `the gamepad's sticks command the walk: ${JSON.stringify(command())}`);
  await page.evaluate(() => { window.testPad = { axes: [0, 0, 0, 0], buttons: [{ pressed: false }, { pressed: false }] }; });
  await daemon.waitState(() => { const c = command(); return c.vx === 0 && c.wz === 0; }, 'the gamepad back at rest: walk 0');
  check(true, 'the gamepad back at rest commands walk 0');
  await page.evaluate(() => { window.testPad = null; });
  await page.evaluate(() => window.comandViewer.send('walk', { vx: 0.2, vy: 0, wz: 0 }));

  // Link poses in the page against the daemon's forward kinematics of the same record.
  await page.evaluate(() => window.comandViewer.subscribe('/tf'));
  await page.waitForFunction(() => window.comandViewer.tf.size > 3, null, { timeout: 10000 });
  const fk = await page.evaluate(async () => {
    const v = window.comandViewer;
    for (let i = 0; i < 200; i += 1) {
      v.frozen = true;
      const key = v.state.time_s.toFixed(6);
      const tf = v.tf.get(key);
      if (tf) {
        const page = v.linkPositions();
        let worst = 0, n = 0, worstLink = '';
        for (const [link, p] of Object.entries(page)) {
          const q = tf[link];
          if (!q) continue;
          const d = Math.hypot(p[0] - q[0], p[1] - q[1], p[2] - q[2]);
          n += 1;
          if (d > worst) { worst = d; worstLink = link; }
        }
        v.frozen = false;
        return { worst, n, worstLink, base: page.Waist, time: key };
      }
      v.frozen = false;
      await new Promise((r) => setTimeout(r, 20));
    }
    return null;
  });
  check(fk !== null, 'a transform message matches a state message');
  check(fk.n >= 40 && fk.worst < 1e-3, `link poses equal the forward kinematics: ${fk.n} links, worst ${(fk.worst * 1e3).toFixed(4)} mm (${fk.worstLink}) at t = ${fk.time} s`);

  // Not blank: pixels of the 3D view that differ from the background.
  const lit = await page.evaluate(() => {
    const src = document.querySelector('#view canvas');
    const c = document.createElement('canvas');
    c.width = src.width; c.height = src.height;
    const g = c.getContext('2d');
    g.drawImage(src, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    let other = 0;
    for (let i = 0; i < d.length; i += 4) {
      if (Math.abs(d[i] - 0x30) + Math.abs(d[i + 1] - 0x34) + Math.abs(d[i + 2] - 0x3a) > 30) other += 1;
    }
    return other / (d.length / 4);
  });
  check(lit > 0.01, `the 3D view is not blank (${(100 * lit).toFixed(1)} % of its pixels are not background)`);
  await page.screenshot({ path: path.join(work, 'viewer.png') });

  // Gains: an out-of-range value typed into the panel is refused with comanctl's message.
  await page.evaluate(() => window.comandViewer.listGains());
  await page.waitForSelector('#gains input[data-name="wbc.friction_mu"]', { timeout: 30000 });
  const spec = JSON.parse(daemon.ctl('gains', 'get', 'wbc.friction_mu').out);
  const bad = String(spec.max * 10 + 1);
  await page.fill('#gains input[data-name="wbc.friction_mu"]', bad);
  await page.click('#gains button[data-set="wbc.friction_mu"]');
  await page.waitForFunction(() => window.comandViewer.lastGainReply, null, { timeout: 30000 });
  const shown = (await page.textContent('#gain_reply')).trim();
  const cli = daemon.ctl('gains', 'set', `wbc.friction_mu=${bad}`);
  const cliMessage = cli.err.trim().replace(/^comanctl: /, '');
  check(cli.code !== 0 && shown === cliMessage, `out-of-range gain refused as by comanctl: "${shown}"`);
  // A valid value typed into the panel is applied (at a cycle boundary): comanctl reads it back.
  const good = spec.value === 0.7 ? '0.65' : '0.7';
  await page.fill('#gains input[data-name="wbc.friction_mu"]', good);
  await page.evaluate(() => { window.comandViewer.lastGainReply = null; });
  await page.click('#gains button[data-set="wbc.friction_mu"]');
  await page.waitForFunction(() => window.comandViewer.lastGainReply, null, { timeout: 30000 });
  await daemon.waitState(() => JSON.parse(daemon.ctl('gains', 'get', 'wbc.friction_mu').out).value === Number(good), `wbc.friction_mu = ${good}`);
  check(/ok/.test(await page.textContent('#gain_reply')), `a valid gain from the panel is applied: comanctl gains get wbc.friction_mu = ${good}`);

  // Live bus loads: measured ones in the state and in the panel, for every bus of the plan.
  await page.waitForFunction(() => (window.comandViewer.state.buses ?? []).length > 0, null, { timeout: 10000 });
  const buses = await page.evaluate(() => ({ state: window.comandViewer.state.buses, plan: window.comandViewer.config.buses,
    cells: [...document.querySelectorAll('#buses td.bus_load')].map((e) => e.textContent) }));
  check(buses.state.length === buses.plan.length && buses.state.every((b, i) => b.load_percent > 1 && b.load_percent <= buses.plan[i].peak_load_percent),
    `live bus loads: ${buses.state.map((b) => `${b.name} ${b.load_percent} %`).join(', ')} (plan peak ${buses.plan.map((b) => b.peak_load_percent.toFixed(1)).join(', ')} %)`);
  check(buses.cells.length === buses.plan.length && buses.cells.every((c) => c !== '-'), `bus panel shows the loads (${buses.cells.join(', ')})`);

  // Stop from the page: the robot finishes its steps and stands.
  await page.click('#stop');
  await daemon.waitState((st) => st === 'standing', 'standing after stop');
  check(true, 'the page\'s stop button stops the walk (standing)');

  // Estop from the page.
  await page.click('#estop');
  await daemon.waitState((s) => s === 'estop', 'estop');
  check(true, 'the page\'s estop button puts the daemon in estop');
  await page.waitForFunction(() => window.comandViewer.state.supervisor_state === 'estop', null, { timeout: 10000 });
  check(true, 'the page shows estop');
  check(errors.length === 0, `no page errors (${errors.join('; ')})`);
  await daemon.stop();
  await replayPhase(browser);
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
