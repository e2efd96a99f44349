// MCAP export of a recorded run (coman-view --export-mcap, docs/viewer.md "MCAP") read back with an
// independent reader, @mcap/core from npm (McapStreamReader: every record; McapIndexedReader: the
// summary, its CRC and the statistics), against the telemetry CSV it came from.
//   node web/tests/mcap_test.mjs BIN_DIR SOURCE_DIR TELEMETRY_DIR WORK_DIR
import fs from 'node:fs';
import path from 'node:path';
import { execFileSync } from 'node:child_process';
import { check, fail } from './daemon.mjs';

const [bin, src, log, work] = process.argv.slice(2);
if (!fs.existsSync(path.join(log, 'comand.csv'))) {
  console.log(`SKIP: no telemetry log in ${log}: the web_browser test writes it (skipped without chromium)`);
  process.exit(77);
}
const mcap = await import('@mcap/core').catch(() => null);
if (!mcap) {
  console.log('SKIP: web/node_modules/@mcap/core is missing (scripts/install-deps.sh runs npm ci in web/)');
  process.exit(77);
}
const { McapStreamReader, McapIndexedReader } = mcap;
const { crc32 } = await import('@foxglove/crc');
fs.mkdirSync(work, { recursive: true });
const file = path.join(work, 'run.mcap');
const rate = 10;
const out = execFileSync(path.join(bin, 'coman-view'), [log, '--config', path.join(src, 'config/comand/sim.yaml'),
  '--export-mcap', file, '--mcap-rate', String(rate)], { encoding: 'utf8' });
check(fs.existsSync(file), out.trim());

// The CSV, the sidecar.
const [head, ...lines] = fs.readFileSync(path.join(log, 'comand.csv'), 'utf8').trim().split('\n');
const cols = head.split(',');
const rows = new Map(lines.map((l) => { const v = l.split(',').map(Number); const r = Object.fromEntries(cols.map((c, i) => [c, v[i]])); return [r.cycle, r]; }));
const meta = JSON.parse(fs.readFileSync(path.join(log, 'comand.meta.json'), 'utf8'));
const t0 = Number(lines[0].split(',')[cols.indexOf('time_s')]);

// Every record through the stream reader (CRC validation on).
const bytes = new Uint8Array(fs.readFileSync(file));
const reader = new McapStreamReader({ validateCrcs: true });
reader.append(bytes);
const records = [];
for (let r; (r = reader.nextRecord());) records.push(r);
check(reader.done(), `the stream reader read the whole file: ${records.length} records, ${bytes.length} bytes`);
const types = records.map((r) => r.type);
check(types[0] === 'Header' && types.at(-1) === 'Footer' && types.includes('DataEnd') && types.includes('Statistics'),
  `record order: Header … DataEnd, summary, Footer (${[...new Set(types)].join(', ')})`);

const channels = new Map(records.filter((r) => r.type === 'Channel').map((c) => [c.id, c]));
const schemas = new Map(records.filter((r) => r.type === 'Schema').map((s) => [s.id, s]));
const topics = Object.fromEntries([...channels.values()].map((c) => [c.topic, schemas.get(c.schemaId).name]));
check(topics['/tf'] === 'foxglove.FrameTransforms' && topics['/truth/tf'] === 'foxglove.FrameTransforms' &&
  topics['/scene'] === 'foxglove.SceneUpdate' && topics['/comand/state'] === 'comand.State' &&
  [...channels.values()].every((c) => c.messageEncoding === 'json' && schemas.get(c.schemaId).encoding === 'jsonschema'),
  `channels: ${JSON.stringify(topics)}`);

// The data section's CRC, computed here over the bytes before DataEnd.
let offset = 8; // magic
let dataEndAt = -1;
for (const r of records) {
  if (r.type === 'DataEnd') { dataEndAt = offset; break; }
  const view = new DataView(bytes.buffer, bytes.byteOffset + offset);
  offset += 1 + 8 + Number(view.getBigUint64(1, true));
}
const dataEnd = records.find((r) => r.type === 'DataEnd');
check(dataEnd.dataSectionCrc !== 0 && dataEnd.dataSectionCrc === crc32(bytes.subarray(0, dataEndAt)),
  `data section CRC-32 ${dataEnd.dataSectionCrc.toString(16)} equals the bytes'`);

// Messages: per record /tf, /truth/tf, /scene, /comand/state, in time order, at most `rate` per second.
const messages = records.filter((r) => r.type === 'Message');
const byTopic = {};
for (const m of messages) (byTopic[channels.get(m.channelId).topic] ??= []).push(m);
const states = byTopic['/comand/state'].map((m) => ({ m, s: JSON.parse(new TextDecoder().decode(m.data)) }));
const n = states.length;
check(n > 20 && Object.values(byTopic).every((a) => a.length === n), `${n} messages on each of ${Object.keys(byTopic).length} channels`);
const times = states.map(({ s }) => s.time_s);
const minGap = Math.min(...times.slice(1).map((t, i) => t - times[i]));
check(minGap >= 1 / rate - 1e-6, `at most ${rate} records per second of log time (smallest gap ${minGap.toFixed(4)} s)`);
const stamp0 = BigInt(Math.round((meta.start_unix_s + (times[0] - t0)) * 1e9));
const dStamp = Number(states[0].m.logTime - stamp0);
check(Math.abs(dStamp) < 1e3 && states.every(({ m }, i) => i === 0 || m.logTime > states[i - 1].m.logTime),
  `log times from the sidecar's wall-clock start (${meta.start_utc}), increasing`);

// The state messages are the log's rows: joints and base equal the CSV.
let worst = 0;
for (const { s } of states) {
  const row = rows.get(s.cycle);
  if (!row) fail(`state of cycle ${s.cycle} is not a row of the log`);
  s.joints.names.forEach((name, j) => { worst = Math.max(worst, Math.abs(s.joints.q[j] - row[`q_${name}`])); });
  for (const [k, a] of [['base_x', 0], ['base_y', 1], ['base_z', 2]]) worst = Math.max(worst, Math.abs(s.base_pos[a] - row[k]));
  if (Math.abs(s.time_s - row.time_s) > 1e-9) fail(`time of cycle ${s.cycle}: ${s.time_s} vs ${row.time_s}`);
}
check(worst < 1e-6, `${n} state messages equal their log rows (joints, base; worst ${worst.toExponential(1)})`);
const tf = JSON.parse(new TextDecoder().decode(byTopic['/tf'][0].data));
check(tf.transforms.length === 44 && tf.transforms.some((t) => t.child_frame_id === 'l_sole'), `/tf: ${tf.transforms.length} transforms`);

// The summary through the indexed reader (footer, summary CRC, statistics).
const indexed = await McapIndexedReader.Initialize({ readable: {
  size: async () => BigInt(bytes.length),
  read: async (o, s) => bytes.subarray(Number(o), Number(o + s)),
} });
const st = indexed.statistics;
check(st && st.messageCount === BigInt(messages.length) && st.channelCount === 4 &&
  [...st.channelMessageCounts.values()].every((c) => c === BigInt(n)) &&
  st.messageStartTime === messages[0].logTime && st.messageEndTime === messages.at(-1).logTime,
  `summary statistics: ${st?.messageCount} messages, ${st?.channelCount} channels (summary CRC checked)`);
console.log(`${process.exitCode ? 0 : 1} passed, ${process.exitCode ? 1 : 0} failed`);
