#!/usr/bin/python3
"""coman-plot on a telemetry log of a real walk (the browser test's comand log, or the
coman-scenario --log of scripts/walk-figures.sh): the figures exist as PNG and SVG, and the plotted
data equal the log's (read here independently with the csv module).
  test_coman_plot.py COMAN_PLOT LOG OUT_DIR     (LOG: a .csv file, or a directory holding comand.csv)"""
import csv
import json
import math
import os
import subprocess
import sys

plot, tel, out = sys.argv[1:4]
os.makedirs(out, exist_ok=True)
log = tel if tel.endswith(".csv") else os.path.join(tel, "comand.csv")
failures = 0


def check(cond, msg):
    global failures
    print(("ok: " if cond else "FAIL: ") + msg)
    failures += 0 if cond else 1


if not os.path.exists(log):
    # The test that writes it (its fixture) skipped: no node, chromium or web/node_modules.
    print(f"skip: no telemetry log of a walk ({log})")
    sys.exit(77)
with open(log, newline="") as f:
    rows = list(csv.DictReader(f))
meta = json.load(open(log[:-len(".csv")] + ".meta.json"))
check(len(meta["run_id"]) == 16 and meta["start_utc"].endswith("Z"), f"sidecar: run id {meta['run_id']}, start {meta['start_utc']}")
units = {c["name"]: c["unit"] for c in meta["columns"]}
check(list(units) == list(rows[0].keys()), "sidecar names every column of the header, in order")
check(units["com_x"] == "m" and units["foot_l_yaw"] == "rad" and units["tau_LKneeSag"] == "N*m" and units["cycle_us"] == "us",
      "units: com_x m, foot_l_yaw rad, tau N*m, cycle_us us")
check(meta["enums"]["supervisor_state"]["4"] == "walking" and meta["enums"]["gait_phase"]["2"] == "single_support",
      f"enum legends: supervisor_state 4 = {meta['enums']['supervisor_state'].get('4')}, gait_phase 2 = {meta['enums']['gait_phase'].get('2')}")

for kind, ext in (("steps", "svg"), ("timeseries", "png"), ("steps", "png"), ("torques", "png")):
    fig = os.path.join(out, f"{kind}.{ext}")
    data = os.path.join(out, f"{kind}.json")
    r = subprocess.run([plot, kind, log, "--out", fig, "--data", data], capture_output=True, text=True)
    check(r.returncode == 0, f"coman-plot {kind} --out {os.path.basename(fig)}: {r.stdout.strip()} {r.stderr.strip()}")
    head = open(fig, "rb").read(200)
    check(os.path.getsize(fig) > 5000 and (head.startswith(b"\x89PNG") if ext == "png" else b"<svg" in open(fig, "rb").read()),
          f"{os.path.basename(fig)} is a {ext.upper()} of {os.path.getsize(fig)} bytes")
    d = json.load(open(data))
    active = [r for r in rows if int(r["contact_mask"]) != 0]
    if kind == "steps":
        check(d["com_x"] == [float(r["com_x"]) for r in active] and d["com_y"] == [float(r["com_y"]) for r in active],
              f"top view CoM path = the log's com_x/com_y ({len(active)} rows)")
        feet, prev = [], None
        for r in rows:
            m = int(r["contact_mask"])
            for bit, side in ((1, "l"), (2, "r")):
                if m & bit and (prev is None or not prev & bit):
                    feet.append([side, float(r[f"foot_{side}_x"]), float(r[f"foot_{side}_y"]), float(r[f"foot_{side}_yaw"])])
            prev = m
        check(d["footprints"] == feet and len(feet) >= 6, f"footprints = the log's touchdowns with yaw ({len(feet)})")
        check(len(d["planned"]) >= 4, f"planned steps drawn: {len(d['planned'])}")
        # A planned step lands within 5 cm of the footprint that followed it (the log is consistent).
        near = sum(1 for p in d["planned"] if min(math.hypot(p[0] - f[1], p[1] - f[2]) for f in feet) < 0.05)
        check(near >= 0.8 * len(d["planned"]), f"{near} of {len(d['planned'])} planned steps within 5 cm of a footprint")
    elif kind == "torques":
        legs = [c[4:] for c in rows[0] if c.startswith("tau_") and c[4] in "LR" and any(k in c for k in ("Hip", "Knee", "Ank"))]
        check(sorted(d["tau"]) == sorted(legs) and len(legs) == 12, f"torques of the 12 leg joints: {sorted(d['tau'])}")
        check(d["t"] == [float(r["time_s"]) for r in active] and all(d["tau"][j] == [float(r["tau_" + j]) for r in active] for j in legs),
              "plotted torques = the log's tau_<joint> columns")
        check(max(abs(v) for v in d["tau"]["LKneeSag"]) > 5, f"the knee carries load (up to {max(abs(v) for v in d['tau']['LKneeSag']):.1f} N*m)")
    else:
        check(d["t"] == [float(r["time_s"]) for r in active] and d["cmd_vx"] == [float(r["cmd_vx"]) for r in active],
              "time series t, cmd_vx = the log's")
        fl = [max(float(r["force_l_z"]), 0) for r in active]
        fr = [max(float(r["force_r_z"]), 0) for r in active]
        zx = [(a * float(r["cop_l_x"]) + b * float(r["cop_r_x"])) / (a + b) if a + b > 1 else None for a, b, r in zip(fl, fr, active)]
        same = all((z is None and math.isnan(p)) or (z is not None and abs(z - p) < 1e-12) for z, p in zip(zx, d["zmp_x"]))
        check(same and len(zx) == len(d["zmp_x"]), "ZMP x = the force-weighted CoP of the log's feet")
        vf = [math.cos(float(r["base_yaw"])) * float(r["com_vel_x"]) + math.sin(float(r["base_yaw"])) * float(r["com_vel_y"]) for r in active]
        check(len(vf) == len(d["v_forward"]) and all(abs(a - b) < 1e-12 for a, b in zip(vf, d["v_forward"])),
              "forward velocity = the log's CoM velocity turned by the base yaw")
        check(max(d["cmd_vx"]) > 0.15, f"the log walks (cmd_vx up to {max(d['cmd_vx'])} m/s)")
print(f"{0 if failures else 1} passed, {1 if failures else 0} failed")
sys.exit(1 if failures else 0)
