#!/usr/bin/python3
"""coman-scenario --view (docs/viewer.md): the live view serves the scenario's run (its terrain,
read-only, the state), paced at real time (--pace 1: not faster than the scenario's time), and
the report equals the one of the same run without --view or pacing.

  test_scenario_view.py BIN_DIR SOURCE_DIR
"""
import json
import os
import signal
import subprocess
import sys
import time
import urllib.request

bin_dir, src = sys.argv[1:3]
scenario = os.path.join(src, "config/scenarios/stand_flat.yaml")
tool = os.path.join(bin_dir, "coman-scenario")
failed = []


def check(cond, msg):
    print(("ok: " if cond else "FAIL: ") + msg, flush=True)
    if not cond:
        failed.append(msg)


t0 = time.monotonic()
plain = subprocess.run([tool, scenario, "--no-timings"], capture_output=True, text=True, check=True).stdout
plain_s = time.monotonic() - t0
# --pace 1: real time. The run's 5 s of scenario time take at least 5 s of wall time between the
# view's start (the first step) and the end of the run.
proc = subprocess.Popen([tool, scenario, "--no-timings", "--view", "--view-port", "0", "--view-hold", "--pace", "1"],
                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
started = None
url = None
ended = False
for line in proc.stderr:  # blocks on the tool's output: no sleeps, no polling of time
    if "live view at " in line:
        started = time.monotonic()
        url = line.split("live view at ")[1].strip()
        config = json.load(urllib.request.urlopen(url + "config.json"))
        check(config["read_only"] is True and config["mode"] == "live" and config["simulated"] is True,
              f"the view is live, simulated and read-only: {config['mode']}, read_only {config['read_only']}")
        terrain = json.load(urllib.request.urlopen(url + "terrain.json"))
        check(terrain["known"] is True and terrain["kind"] == "flat", f"terrain of the scenario: {terrain}")
    if "the run ended" in line:
        ended = True
        paced_s = time.monotonic() - started
        check(paced_s >= 0.95 * 5.0, f"--pace 1: 5 s of scenario in {paced_s:.2f} s of wall time (unpaced: {plain_s:.2f} s for the whole run)")
        page = urllib.request.urlopen(url).read().decode()
        check("<title>comand" in page, "the page is served after the run (--view-hold)")
        proc.send_signal(signal.SIGTERM)
        break
out, _ = proc.communicate(timeout=60)
check(url is not None and ended, f"coman-scenario printed the view's address ({url}) and the end of the run")
check(proc.returncode == 0, f"coman-scenario --view exited with {proc.returncode}")
check(json.loads(out) == json.loads(plain), "the report equals the run without --view")
print(f"{len(failed)} failed")
sys.exit(1 if failed else 0)
