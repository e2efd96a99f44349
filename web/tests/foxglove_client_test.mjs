// Foxglove WebSocket client test (docs/viewer.md): the protocol's own npm client
// (@foxglove/ws-protocol) connects to comand's viewer, subscribes to /tf and receives
// foxglove.FrameTransforms with every link of the robot; calls the /comand/request service.
//   node web/tests/foxglove_client_test.mjs BIN_DIR SOURCE_DIR WORK_DIR
import foxglove from '@foxglove/ws-protocol';
import WebSocket from 'ws';

const { FoxgloveClient } = foxglove;
import { Daemon, check, fail } from './daemon.mjs';

const [bin, src, work] = process.argv.slice(2);
const daemon = new Daemon(bin, src, work);
let client;
try {
  const url = await daemon.start();
  await daemon.waitState((s) => s === 'standing', 'standing');
  const wsUrl = url.replace('http://', 'ws://');
  client = new FoxgloveClient({ ws: new WebSocket(wsUrl, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]) });
  const result = await new Promise((resolve, reject) => {
    const channels = new Map();
    let info = null;
    const times = [];
    const tfs = [];
    const scenes = [];
    let tfSub = null, sceneSub = null;
    client.on('error', (e) => reject(new Error(`client error: ${e}`)));
    client.on('serverInfo', (i) => { info = i; });
    client.on('advertise', (list) => {
      for (const c of list) channels.set(c.id, c);
      const tf = list.find((c) => c.topic === '/tf');
      if (!tf) reject(new Error('no /tf channel advertised'));
      tfSub = client.subscribe(tf.id);
      const sc = list.find((c) => c.topic === '/scene');
      if (sc) sceneSub = client.subscribe(sc.id);
    });
    client.on('advertiseServices', (services) => {
      const svc = services.find((s) => s.name === '/comand/request');
      if (!svc) return;
      const payload = new TextEncoder().encode(JSON.stringify({ cmd: 'status', args: {} }));
      client.sendServiceCallRequest({ serviceId: svc.id, callId: 7, encoding: 'json', data: new DataView(payload.buffer) });
    });
    let service = null;
    client.on('serviceCallResponse', (r) => {
      service = JSON.parse(new TextDecoder().decode(r.data));
    });
    client.on('message', ({ subscriptionId, data }) => {
      if (subscriptionId === sceneSub) { if (scenes.length < 3) scenes.push(JSON.parse(new TextDecoder().decode(data))); return; }
      if (subscriptionId !== tfSub) return;
      times.push(performance.now());
      tfs.push(JSON.parse(new TextDecoder().decode(data)));
      if (times.length >= 100 && service && scenes.length >= 2) {
        resolve({ info, channels, tfs, service, scenes, rate: (1000 * (times.length - 1)) / (times[times.length - 1] - times[0]) });
      }
    });
  });
  check(result.info.name === 'comand' && result.info.capabilities.includes('services'), 'serverInfo: comand, services');
  const topics = [...result.channels.values()].map((c) => `${c.topic}:${c.schemaName}`);
  check(topics.includes('/tf:foxglove.FrameTransforms') && topics.includes('/scene:foxglove.SceneUpdate'),
    `channels advertised: ${topics.join(', ')}`);
  const last = result.tfs[result.tfs.length - 1];
  const frames = new Set(last.transforms.map((t) => t.child_frame_id));
  check(frames.has('Waist') && frames.has('l_sole') && frames.has('r_sole') && last.transforms.length >= 40,
    `transforms received: ${last.transforms.length} frames incl. Waist, l_sole, r_sole`);
  const w = last.transforms.find((t) => t.child_frame_id === 'Waist');
  const qn = Math.hypot(w.rotation.x, w.rotation.y, w.rotation.z, w.rotation.w);
  check(Math.abs(qn - 1) < 1e-6 && w.translation.z > 0.3 && w.translation.z < 0.8,
    `base transform plausible: z = ${w.translation.z.toFixed(3)} m, |q| = ${qn.toFixed(6)}`);
  const t0 = result.tfs[0].transforms[0].timestamp;
  const t1 = last.transforms[0].timestamp;
  check(t1.sec + 1e-9 * t1.nsec > t0.sec + 1e-9 * t0.nsec, 'transform timestamps advance');
  check(result.service.ok === true && result.service.result.state === 'standing',
    `service /comand/request answers status (state ${result.service.result?.state})`);
  // The ground, once, as the first /scene message: the simulator's flat ground as a triangle list.
  const ground = result.scenes[0].entities.find((e) => e.id === 'terrain');
  const tri = ground?.triangles?.[0];
  check(tri && tri.points.length === 4 && tri.indices.length === 6 && tri.points.every((p) => p.z === 0) &&
    result.scenes.slice(1).every((m) => !m.entities.some((e) => e.id === 'terrain')),
    `/scene: the terrain entity first and once (${tri?.points.length} points, ${tri?.indices.length / 3} triangles at z = 0)`);
  check(result.rate >= 30, `transforms arrive at ${result.rate.toFixed(1)} Hz (>= 30)`);
} catch (e) {
  if (!process.exitCode) process.exitCode = 1;
  console.error(e);
  console.error(daemon.log.split('\n').slice(-20).join('\n'));
} finally {
  client?.close();
  const code = await daemon.stop();
  console.log(`comand exited with ${code}`);
}
const failed = process.exitCode ? 1 : 0;
console.log(`${failed ? 0 : 1} passed, ${failed} failed`);
