#!/usr/bin/env bash
# The closed-loop figures of docs/walking.md, like the paper's Fig. 3 and 4: runs a scenario
# through coman-scenario (the daemon runtime on the simulator) with --log (comand's telemetry
# format, docs/telemetry.md) and draws it with scripts/coman-plot:
#   OUT_DIR/walk-steps.png       top view: CoM, rotated footprints, planned next steps (Fig. 4)
#   OUT_DIR/walk-timeseries.png  CoM and ZMP in x and y, forward velocity against the command (Fig. 3)
#   OUT_DIR/walk-torques.png     commanded leg joint torques
# The log (walk.csv, walk.meta.json), the report and the plotted arrays (walk-*.json) go to
# LOG_DIR (default /tmp/comand/walk-figures).
#   scripts/walk-figures.sh [OUT_DIR [SCENARIO.yaml [LOG_DIR]]]   (default: docs/img, walk_turn_0p2_30s)
# COMAND_BUILD_DIR (default build) holds the programs. Exit: 0, or the first failing step's code.
set -euo pipefail
src=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-$src/docs/img}
scenario=${2:-$src/config/scenarios/walk_turn_0p2_30s.yaml}
logs=${3:-/tmp/comand/walk-figures}
bin=${COMAND_BUILD_DIR:-$src/build}/bin
mkdir -p "$out" "$logs"
log=$logs/walk.csv
"$bin/coman-scenario" "$scenario" --log "$log" --log-decimation 5 --no-timings --report "$logs/report.json"
for kind in steps timeseries torques; do
  "$src/scripts/coman-plot" "$kind" "$log" --out "$out/walk-$kind.png" --data "$logs/walk-$kind.json"
done
