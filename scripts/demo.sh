#!/usr/bin/env bash
# The main job: starts comand on the simulated COMAN (config/comand/sim.yaml: the Bullet world and
# emulated CAN drives inside the daemon), drives it through comanctl — stand, walk 0.2 m/s, turn,
# tune a gain, stop — prints the status at each step, then shuts the daemon down cleanly.
#   scripts/demo.sh [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-${COMAND_BUILD_DIR:-build}}
bin="$build/bin"
sock=/tmp/comand/comand.sock
ctl() { "$bin/comanctl" --socket "$sock" "$@"; }
rt_flag=()
[[ $(id -u) -eq 0 ]] || rt_flag=(--no-realtime)  # SCHED_FIFO and mlockall need privileges
mkdir -p "$(dirname "$sock")"
"$bin/comand" --config config/comand/sim.yaml --socket "$sock" "${rt_flag[@]}" --duration 120 --status-json \
  > /tmp/comand/demo-status.json 2> >(sed 's/^/[comand] /' >&2) &
pid=$!
trap 'kill $pid 2>/dev/null || true' EXIT
for _ in $(seq 100); do [[ -S $sock ]] && break; sleep 0.1; done
state() { ctl --json status | sed -n 's/.*"state": "\([a-z]*\)".*/\1/p' | head -n 1; }
for _ in $(seq 100); do [[ $(state) == standing ]] && break; sleep 0.1; done
echo "== comand is up: status =="
ctl status
echo "== comanctl walk --vx 0.2 (8 s) =="
ctl walk --vx 0.2
sleep 8
ctl status | grep -E '^(state|gait|command|estimate.com |sim_time_s|counters)'
echo "== comanctl walk --vx 0.2 --wz 0.3 (turning, 5 s) =="
ctl walk --vx 0.2 --wz 0.3
sleep 5
ctl status | grep -E '^(state|gait|command|estimate.base_rpy_deg)'
echo "== comanctl gains set gait.swing_clearance_m=0.05 (applied at a cycle boundary) =="
ctl gains set gait.swing_clearance_m=0.05
ctl gains get gait.swing_clearance_m
echo "== comanctl stop =="
ctl stop
for _ in $(seq 100); do [[ $(state) == standing ]] && break; sleep 0.1; done
ctl status | grep -E '^(state|gait|counters|rt|timing_us|telemetry)'
ctl bus
kill -TERM $pid
wait $pid
trap - EXIT
echo "== comand stopped cleanly; final status in /tmp/comand/demo-status.json, telemetry in /tmp/comand/telemetry =="
