#!/usr/bin/python3
"""scripts/walk-figures.sh, the command docs/walking.md gives for its closed-loop figures: it runs
(coman-scenario --log, then coman-plot steps, timeseries, torques), the figures are PNGs, and the
scenario's log is comand's telemetry format (the sidecar names every column of the header, the
ground truth is in it), which coman-view opens. The log stays for coman_plot_scenario_log and
web_mcap_export (fixture scenario_walk_log).
  test_walk_figures.py SOURCE_DIR BUILD_DIR WORK_DIR"""
import csv
import json
import os
import subprocess
import sys

src, build, work = sys.argv[1:4]
failures = 0


def check(cond, msg):
    global failures
    print(("ok: " if cond else "FAIL: ") + msg, flush=True)
    failures += 0 if cond else 1


img, logs = os.path.join(work, "img"), os.path.join(work, "log")
env = dict(os.environ, COMAND_BUILD_DIR=build)
r = subprocess.run([os.path.join(src, "scripts/walk-figures.sh"), img,
                    os.path.join(src, "config/scenarios/walk_0p3.yaml"), logs],  # 12 s (the docs' figures: the 30 s turn)
                   env=env, capture_output=True, text=True)
check(r.returncode == 0, f"scripts/walk-figures.sh exits 0 ({r.returncode}): {r.stdout.strip()} {r.stderr.strip()[-500:]}")
if r.returncode != 0:
    sys.exit(1)
for kind in ("steps", "timeseries", "torques"):
    f = os.path.join(img, f"walk-{kind}.png")
    check(os.path.exists(f) and open(f, "rb").read(8) == b"\x89PNG\r\n\x1a\n" and os.path.getsize(f) > 20000,
          f"walk-{kind}.png is a PNG ({os.path.getsize(f) if os.path.exists(f) else 0} bytes)")
log = os.path.join(logs, "walk.csv")
with open(log, newline="") as f:
    rows = list(csv.DictReader(f))
meta = json.load(open(os.path.join(logs, "walk.meta.json")))
report = json.load(open(os.path.join(logs, "report.json")))
check([c["name"] for c in meta["columns"]] == list(rows[0].keys()), f"the sidecar names the {len(rows[0])} columns of the header")
check(len(meta["run_id"]) == 16 and len(meta["joint_names"]) == 23, f"run id {meta['run_id']}, {len(meta['joint_names'])} joints")
cycles = [int(x["cycle"]) for x in rows]
check(all(b - a == 5 for a, b in zip(cycles, cycles[1:])), "--log-decimation 5: every 5th cycle")
check(len(rows) == int(report["sim_time_s"] / 0.005) + 1, f"{len(rows)} rows for {report['sim_time_s']} s of scenario")
check(all(x["truth_valid"] == "1" for x in rows) and all(x["dropped"] == "0" for x in rows), "ground truth in every row, nothing dropped")
check(not report["fell"] and report["steps"] > 20, f"the walk: {report['steps']} steps, fell {report['fell']}")
r = subprocess.run([os.path.join(build, "bin/coman-view"), log, "--config", os.path.join(src, "config/comand/sim.yaml"),
                    "--export-mcap", os.path.join(work, "open.mcap"), "--mcap-rate", "1"], capture_output=True, text=True)
check(r.returncode == 0 and "records" in r.stdout, f"coman-view opens the scenario's log: {r.stdout.strip()} {r.stderr.strip()}")
# --log refuses a name without .csv (bad command line: 2) and names a folder it cannot create (1).
tool = os.path.join(build, "bin/coman-scenario")
stand = os.path.join(src, "config/scenarios/stand_flat.yaml")
r = subprocess.run([tool, stand, "--log", os.path.join(work, "x.txt")], capture_output=True, text=True)
check(r.returncode == 2 and "must end in .csv" in r.stderr, f"--log x.txt: exit {r.returncode}, {r.stderr.strip()}")
r = subprocess.run([tool, stand, "--log", "/proc/comand-no/x.csv"], capture_output=True, text=True)
check(r.returncode == 1 and "'/proc/comand-no' cannot be created" in r.stderr, f"--log /proc/comand-no/x.csv: exit {r.returncode}, {r.stderr.strip()}")
print(f"{0 if failures else 1} passed, {1 if failures else 0} failed")
sys.exit(1 if failures else 0)
