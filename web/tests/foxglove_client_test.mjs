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

  // A stalled client (subscribed to every channel, never reads its socket) beside readers: the
  // server drops frames for it once its socket buffers are full, and every reader still gets
  // state at >= 30 Hz.
  const stalled = new WebSocket(wsUrl, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  await new Promise((resolve) => stalled.on('message', (data, binary) => {
    if (binary) return;
    const m = JSON.parse(data.toString());
    if (m.op !== 'advertise') return;
    stalled.send(JSON.stringify({ op: 'subscribe', subscriptions: m.channels.map((c) => ({ id: c.id, channelId: c.id })) }));
    stalled._socket.pause();  // reads nothing from now on
    resolve();
  }));
  const stats = async () => (await fetch(`${url}stats.json`)).json();
  const stalledId = (await stats()).sessions_total;
  let st = null;
  for (let i = 0; i < 5000; i += 1) {  // polls until its buffers are full and frames are dropped
    st = (await stats()).sessions.find((x) => x.session === stalledId);
    if (st && st.frames_dropped >= 50) break;
    await new Promise((r) => setTimeout(r, 10));
  }
  // Its backlog is bounded too: a small kernel send buffer (SO_SNDBUF 64 kB) holds only a few
  // ticks, so frames are dropped after < 100 frames (25 ticks, 0.5 s) went into the socket, not
  // after seconds of them (469 frames with the 4 MB the kernel autotunes on loopback).
  check(st && st.frames_dropped >= 50 && st.queued <= 8 && st.channels.length === 4 && st.frames_sent < 100,
    `stalled client: ${st?.frames_dropped} frames dropped, ${st?.queued} queued (bounded), ${st?.frames_sent} sent before`);
  const reader = () => new Promise((resolve, reject) => {
    const c = new FoxgloveClient({ ws: new WebSocket(wsUrl, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]) });
    const t = [];
    let sub = null, last = -1, distinct = 0;
    c.on('error', (e) => reject(new Error(`reader: ${e}`)));
    c.on('advertise', (list) => { sub = c.subscribe(list.find((x) => x.topic === '/comand/state').id); });
    c.on('message', ({ subscriptionId, data }) => {
      if (subscriptionId !== sub) return;
      const m = JSON.parse(new TextDecoder().decode(data));
      t.push(performance.now());
      if (m.cycle !== last) distinct += 1;
      last = m.cycle;
      if (t.length === 150) { c.close(); resolve({ rate: (1000 * (t.length - 1)) / (t[t.length - 1] - t[0]), distinct }); }
    });
  });
  const readers = await Promise.all([reader(), reader(), reader()]);
  check(readers.every((r) => r.rate >= 30 && r.distinct >= 100),
    `3 readers beside the stalled client: state at ${readers.map((r) => r.rate.toFixed(1)).join(', ')} Hz (>= 30), ${readers.map((r) => r.distinct).join(', ')} of 150 distinct`);
  const st2 = (await stats()).sessions.find((x) => x.session === stalledId);
  check(st2 && st2.frames_dropped > st.frames_dropped && st2.queued <= 8,
    `the stalled client is still connected, still dropped (${st2?.frames_dropped}), ${st2?.queued} queued`);
  check(daemon.state() === 'standing', 'the daemon still stands');
  stalled.terminate();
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
