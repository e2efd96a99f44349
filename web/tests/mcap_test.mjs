// MCAP export of a recorded run (coman-view --export-mcap, docs/viewer.md "MCAP") read back with an
// independent reader, @mcap/core from npm (McapStreamReader: every record; McapIndexedReader: the
// summary, its CRC and the statistics), against the telemetry CSV it came from.
//   node web/tests/mcap_test.mjs BIN_DIR SOURCE_DIR LOG WORK_DIR   (LOG: a .csv, or a directory with comand.csv)
import fs from 'node:fs';
import path from 'node:path';
import { execFileSync } from 'node:child_process';
import { check, fail } from './daemon.mjs';

const [bin, src, log, work] = process.argv.slice(2);
const csvFile = log.endsWith('.csv') ? log : path.join(log, 'comand.csv');
const metaFile = csvFile.replace(/\.csv$/, '.meta.json');
if (!fs.existsSync(csvFile)) {
  console.log(`SKIP: no telemetry log ${csvFile} (the test that writes it skipped)`);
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
const rate = 20;
const out = execFileSync(path.join(bin, 'coman-view'), [log, '--config', path.join(src, 'config/comand/sim.yaml'),
  '--export-mcap', file, '--mcap-rate', String(rate)], { encoding: 'utf8' });
check(fs.existsSync(file), out.trim());

// The CSV, the sidecar.
const [head, ...lines] = fs.readFileSync(csvFile, 'utf8').trim().split('\n');
const cols = head.split(',');
const rows = new Map(lines.map((l) => { const v = l.split(',').map(Number); const r = Object.fromEntries(cols.map((c, i) => [c, v[i]])); return [r.cycle, r]; }));
const meta = JSON.parse(fs.readFileSync(metaFile, 'utf8'));
const t0 = Number(lines[0].split(',')[cols.indexOf('time_s')]);

// Every record through the stream reader (CRC validation on).
const bytes = new Uint8Array(fs.readFileSync(file));
const reader = new McapStreamReader({ validateCrcs: true, includeChunks: true });
reader.append(bytes);
const records = [];
for (let r; (r = reader.nextRecord());) records.push(r);
check(reader.done(), `the stream reader read the whole file: ${records.length} records, ${bytes.length} bytes`);
const types = records.map((r) => r.type);
check(types[0] === 'Header' && types.at(-1) === 'Footer' && types.includes('DataEnd') && types.includes('Statistics') &&
  types.includes('Chunk') && types.includes('MessageIndex') && types.includes('ChunkIndex'),
  `record order: Header … Chunks with message indexes, DataEnd, summary with chunk indexes, Footer (${[...new Set(types)].join(', ')})`);
const chunks = records.filter((r) => r.type === 'Chunk');
check(chunks.length >= 2 && chunks.every((c) => c.compression === '' && c.uncompressedCrc !== 0),
  `${chunks.length} uncompressed chunks, each with its CRC (checked by the reader)`);

const channels = new Map(records.filter((r) => r.type === 'Channel').map((c) => [c.id, c]));
const schemas = new Map(records.filter((r) => r.type === 'Schema').map((s) => [s.id, s]));
const topics = Object.fromEntries([...channels.values()].map((c) => [c.topic, schemas.get(c.schemaId).name]));
check(topics['/tf'] === 'foxglove.FrameTransforms' && topics['/truth/tf'] === 'foxglove.FrameTransforms' &&
  topics['/scene'] === 'foxglove.SceneUpdate' && topics['/comand/state'] === 'comand.State' &&
  [...channels.values()].every((c) => c.messageEncoding === 'json' && schemas.get(c.schemaId).encoding === 'jsonschema'),
  `channels: ${JSON.stringify(topics)}`);

// The data section's CRC, computed here over the bytes before DataEnd.
let offset = 8; // magic; then the top-level records (opcode, u64 length, content) up to DataEnd (0x0f)
let dataEndAt = -1;
while (offset < bytes.length) {
  const view = new DataView(bytes.buffer, bytes.byteOffset + offset);
  if (view.getUint8(0) === 0x0f) { dataEndAt = offset; break; }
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
check(indexed.chunkIndexes.length === chunks.length && st.chunkCount === chunks.length,
  `summary: ${indexed.chunkIndexes.length} chunk indexes, statistics chunk count ${st.chunkCount}`);
// Indexed reading: every message, and a time window of one topic found through the indexes.
const all = [];
for await (const m of indexed.readMessages()) all.push(m);
check(all.length === messages.length && all.every((m, i) => m.logTime === messages[i].logTime && m.channelId === messages[i].channelId),
  `the indexed reader returns the ${all.length} messages in the stream's order`);
const stateId = [...channels.values()].find((c) => c.topic === '/comand/state').id;
const from = states[Math.floor(n / 3)].m.logTime, to = states[Math.floor(n / 2)].m.logTime;
const window = [];
for await (const m of indexed.readMessages({ startTime: from, endTime: to, topics: ['/comand/state'] })) window.push(m);
const expected = states.filter(({ m }) => m.logTime >= from && m.logTime <= to);
check(window.length === expected.length && window.length > 5 && window.every((m, i) => m.channelId === stateId &&
  m.logTime === expected[i].m.logTime && m.sequence === expected[i].m.sequence),
  `a time window of /comand/state through the chunk and message indexes: ${window.length} messages, as in the stream`);
console.log(`${process.exitCode ? 0 : 1} passed, ${process.exitCode ? 1 : 0} failed`);
