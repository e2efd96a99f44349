#!/usr/bin/python3
"""Runs the shell commands shown in README.md and docs/*.md (docs/tools.md "Docs test"), so the
docs cannot drift from the programs: every command of a ```sh block and every `$ ` line of another
block must have an entry in tests/docs/commands.txt (DOC | HOW | COMMAND) saying how it is checked — run (exit 0),
exit N, output (stdout and stderr equal the lines shown under it), or skip with a reason. An
entry that matches no command fails too (the docs changed). Commands run in a folder of links to the
source tree (build -> BUILD_DIR) with build/bin first on PATH; the file's SUBST lines move absolute paths into a scratch folder.
comanctl commands run against a comand started here on the simulator (config/comand/sim.yaml).
The parameter names the docs show are checked by test_docs_params (C++, against the registry).
  docs_commands.py SOURCE_DIR BUILD_DIR WORK_DIR"""
import glob
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

src, build, work = (os.path.abspath(a) for a in sys.argv[1:4])
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)
failures = []


def check(cond, msg):
    print(("ok: " if cond else "FAIL: ") + msg, flush=True)
    if not cond:
        failures.append(msg)


def strip_comment(line):
    """The line without a trailing ` # comment` outside quotes."""
    quote = None
    for i, c in enumerate(line):
        if quote:
            quote = None if c == quote else quote
        elif c in "'\"":
            quote = c
        elif c == "#" and (i == 0 or line[i - 1] in " \t"):
            return line[:i].rstrip()
    return line.rstrip()


def commands(doc):
    """(command, shown output lines) of a document, in order."""
    text = open(os.path.join(src, doc)).read()
    out = []
    for m in re.finditer(r"^```(\w*)\n(.*?)^```", text, re.S | re.M):
        lang, body = m.group(1), m.group(2).split("\n")
        if lang in ("sh", "bash", "shell"):
            cmd = None
            for line in body:
                if not line.strip() or line.lstrip().startswith("#"):
                    continue
                if cmd is not None and (cmd.endswith("\\") or line[:1] in " \t"):
                    cmd = (cmd[:-1] if cmd.endswith("\\") else cmd) + "\n" + strip_comment(line)
                    continue
                if cmd is not None:
                    out.append((cmd, None))
                cmd = strip_comment(line)
            if cmd is not None:
                out.append((cmd, None))
        elif lang in ("", "console"):
            cur = None
            for line in body:
                if line.startswith("$ "):
                    if cur:
                        out.append(cur)
                    cur = (line[2:].rstrip(), [])
                elif cur is not None:
                    cur[1].append(line)
            if cur:
                out.append(cur)
    return [(c, None if o is None else "\n".join(o).strip("\n")) for c, o in out]


entries, substs = [], []
for n, line in enumerate(open(os.path.join(src, "tests/docs/commands.txt")), 1):
    if not line.strip() or line.startswith("#"):
        continue
    parts = [p.strip() for p in line.rstrip("\n").split(" | ", 2)]
    if parts[0] == "SUBST" and len(parts) == 3:
        substs.append((parts[1], parts[2].replace("{work}", work)))
        continue
    if len(parts) != 3:
        check(False, f"commands.txt line {n}: expected 'DOC | HOW | COMMAND': {line.strip()}")
        continue
    entries.append({"doc": parts[0], "how": parts[1], "cmd": parts[2], "line": n, "used": 0})


def entry_for(doc, cmd):
    cmd = cmd.replace("\n", "\\n")  # continuation lines as in commands.txt
    for e in entries:
        if e["doc"] != doc:
            continue
        if e["cmd"] == cmd or (e["cmd"].endswith("*") and cmd.startswith(e["cmd"][:-1])):
            return e
    return None


env = dict(os.environ, PATH=os.path.join(build, "bin") + ":" + os.environ["PATH"], COMAND_BUILD_DIR=build,
           MPLBACKEND="Agg", LC_ALL="C.UTF-8")
daemon = None


def start_daemon():
    """comand on the simulator, its socket in the scratch folder (COMAND_SOCKET), standing."""
    global daemon
    sock = os.path.join(work, "comand.sock")
    env["COMAND_SOCKET"] = sock
    daemon = subprocess.Popen([os.path.join(build, "bin/comand"), "--config", "config/comand/sim.yaml", "--socket", sock,
                               "--no-realtime", "--duration", "120"], cwd=src, env=env,
                              stdout=subprocess.DEVNULL, stderr=open(os.path.join(work, "comand.log"), "w"))
    state = None
    for _ in range(600):  # poll the daemon's state (each status call waits for its answer)
        if daemon.poll() is not None:
            break
        r = subprocess.run(["comanctl", "--json", "status"], env=env, capture_output=True, text=True)
        if r.returncode == 0:
            state = json.loads(r.stdout).get("state")
            if state in ("standing", "damping", "estop"):
                break
        time.sleep(0.1)
    check(state in ("standing", "damping", "estop"), f"comand for the comanctl examples is up (state {state})")


# Commands run in a folder of links to the source tree (and build -> BUILD_DIR), so what they
# write with a relative name (--out top.svg) lands in the scratch folder, not in the sources.
run_dir = os.path.join(work, "run")
os.makedirs(run_dir)
for name in os.listdir(src):
    if name not in ("build", ".git"):
        os.symlink(os.path.join(src, name), os.path.join(run_dir, name))
os.symlink(build, os.path.join(run_dir, "build"))

docs = ["README.md"] + sorted(os.path.relpath(p, src) for p in glob.glob(os.path.join(src, "docs/*.md")))
ran = skipped = 0
t0 = time.monotonic()
for doc in docs:
    for cmd, shown in commands(doc):
        e = entry_for(doc, cmd)
        label = f"{doc}: {cmd.splitlines()[0][:100]}"
        if e is None:
            check(False, f"{label}: no entry in tests/docs/commands.txt (add: {doc} | HOW | {cmd.replace(chr(10), chr(92) + 'n')})")
            continue
        e["used"] += 1
        how = e["how"]
        if how.startswith("skip:"):
            skipped += 1
            continue
        run = cmd
        for a, b in substs:
            run = run.replace(a, b)
        if re.match(r"^(comanctl|\S+/comanctl)\b", run) and "--socket" not in run and daemon is None:
            start_daemon()
        r = subprocess.run(["bash", "-c", run], cwd=run_dir, env=env, capture_output=True, text=True)
        ran += 1
        got = (r.stdout + r.stderr).strip("\n")
        if how == "run":
            check(r.returncode == 0, f"{label}: exit {r.returncode} {r.stderr.strip()[-300:]}")
        elif how.startswith("exit "):
            check(r.returncode == int(how[5:]), f"{label}: exit {r.returncode}, the docs say {how[5:]}")
        elif how == "output":
            check(shown is not None and got == shown, f"{label}: output as shown" +
                  ("" if got == shown else f"\n  shown: {shown!r}\n  got:   {got!r}"))
        else:
            check(False, f"commands.txt line {e['line']}: unknown HOW '{how}'")
for e in entries:
    if e["used"] == 0:
        check(False, f"commands.txt line {e['line']}: '{e['cmd'][:80]}' matches no command of {e['doc']} (stale entry)")
if daemon is not None:
    daemon.send_signal(signal.SIGTERM)
    daemon.wait()
print(f"{ran} commands run, {skipped} skipped with a reason, {time.monotonic() - t0:.1f} s")
print(f"{0 if failures else 1} passed, {1 if failures else 0} failed")
sys.exit(1 if failures else 0)
