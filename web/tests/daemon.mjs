// Test support: starts comand on the simulated COMAN (config/comand/sim.yaml with the live view on
// a free port) in a temporary directory, and runs comanctl against it.
import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';

export function fail(msg) {
  console.error(`FAIL: ${msg}`);
  process.exitCode = 1;
  throw new Error(msg);
}

const t0 = performance.now();
export function check(cond, msg) {
  if (!cond) fail(msg);
  console.log(`ok (${((performance.now() - t0) / 1000).toFixed(1)} s): ${msg}`);
}

// The shipped sim.yaml made runnable from `work`: absolute paths, a private gains file, the
// deadline rules relaxed (an unprivileged daemon on a loaded 2-core machine misses deadlines;
// real-time behaviour is measured by rt-jitter, not here), as tests/daemon/test_comand_cli.cpp does.
export function relaxDeadlines(text) {
  return text.replace('deadline_miss_streak: 20', 'deadline_miss_streak: 100000')
    .replace('deadline_window_misses: 100', 'deadline_window_misses: 1000')
    .replace('stall_timeout_s: 1.0', 'stall_timeout_s: 5.0');
}

export function writeConfig(src, work) {
  const dir = path.join(src, 'config/comand');
  let text = fs.readFileSync(path.join(dir, 'sim.yaml'), 'utf8');
  text = text.replaceAll(': ../', `: ${dir}/../`).replace('[../controller]', `[${work}, ${dir}/../controller]`);
  fs.copyFileSync(path.join(src, 'config/controller/coman.yaml'), path.join(work, 'gains.yaml'));
  text = text.replace(/^controller_params: .*$/m, `controller_params: ${work}/gains.yaml`);
  text = relaxDeadlines(text);
  const file = path.join(work, 'sim.yaml');
  fs.writeFileSync(file, text);
  return file;
}

export class Daemon {
  // `makeConfig(src, work)` writes the daemon configuration into `work` and returns its path
  // (default: the shipped sim.yaml, writeConfig).
  constructor(bin, src, work, makeConfig = writeConfig) {
    this.bin = bin;
    this.work = work;
    fs.rmSync(work, { recursive: true, force: true });
    fs.mkdirSync(work, { recursive: true });
    this.socket = path.join(work, 'comand.sock');
    this.telemetry = path.join(work, 'telemetry');
    this.config = makeConfig(src, work);
    this.log = '';
  }

  // Resolves with the viewer's URL once comand logs it.
  start(extraArgs = []) {
    this.proc = spawn(path.join(this.bin, 'comand'),
      ['--config', this.config, '--socket', this.socket, '--telemetry-dir', this.telemetry,
        '--viewer-port', '0', '--no-realtime', '--duration', '240', ...extraArgs],
      { stdio: ['ignore', 'pipe', 'pipe'] });
    this.proc.stdout.on('data', () => {});
    this.exited = new Promise((resolve) => this.proc.on('exit', (code) => resolve(code)));
    return new Promise((resolve, reject) => {
      this.proc.stderr.on('data', (d) => {
        this.log += d.toString();
        const m = this.log.match(/viewer: serving (http:\/\/[0-9.]+:\d+\/)/);
        if (m && !this.url) {
          this.url = m[1];
          resolve(this.url);
        }
      });
      this.exited.then((code) => reject(new Error(`comand exited (${code}) before serving:\n${this.log}`)));
    });
  }

  // comanctl with its stdout, stderr and exit status.
  ctl(...args) {
    try {
      const out = execFileSync(path.join(this.bin, 'comanctl'), ['--socket', this.socket, '--json', ...args],
        { encoding: 'utf8', stdio: ['ignore', 'pipe', 'pipe'] });
      return { code: 0, out, err: '' };
    } catch (e) {
      return { code: e.status, out: e.stdout ?? '', err: e.stderr ?? '' };
    }
  }

  state() {
    const r = this.ctl('status');
    if (r.code !== 0) return null;
    return JSON.parse(r.out).state;
  }

  // Polls comanctl status until `pred(state)`; fails after `tries` polls (each a socket round trip).
  async waitState(pred, what, tries = 3000) {
    for (let i = 0; i < tries; i += 1) {
      const s = this.state();
      if (s && pred(s)) return s;
      if (this.proc.exitCode !== null) fail(`comand exited while waiting for ${what}:\n${this.log}`);
      await new Promise((r) => setImmediate(r));
    }
    fail(`daemon never reached ${what} (state ${this.state()})`);
    return null;
  }

  async stop() {
    if (this.proc && this.proc.exitCode === null) {
      this.proc.kill('SIGTERM');
      return this.exited;
    }
    return this.proc?.exitCode;
  }
}
