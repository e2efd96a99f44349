#!/usr/bin/env bash
# ctest campaign_slurm: the tiny campaign through a real single-node Slurm (scripts/slurm-test-cluster.sh)
# as a 2-task job array, collected, and compared with the local pool: same rows apart from timings.
#   slurm_campaign_test.sh COMAN_CAMPAIGN CAMPAIGN.yaml WORKDIR
# Exit 77 (skip) only when the cluster cannot start (the reason is printed).
set -euo pipefail
bin=$1
campaign=$2
work=$(realpath -m "$3")
here=$(cd "$(dirname "$0")/../.." && pwd)

inner() {
  set -euo pipefail
  rm -rf "$work/job" "$work/local.sqlite"
  "$bin" submit "$campaign" --dir "$work/job" --tasks 2 --wait
  "$bin" collect "$work/job"
  "$bin" run "$campaign" --db "$work/local.sqlite" --jobs 2 --progress none
  n=$("$bin" query "$work/job/results.sqlite" "SELECT COUNT(*) FROM runs WHERE status = 'ok'" | tail -n 1)
  slices=$("$bin" query "$work/job/results.sqlite" "SELECT COUNT(DISTINCT slice) FROM runs" | tail -n 1)
  expected=$("$bin" list "$campaign" | wc -l)
  echo "slurm_campaign_test: $n ok rows from $slices slices (campaign has $expected runs)"
  [[ $n -eq $expected && $slices -eq 2 ]] || { echo "FAIL: expected $expected ok rows from 2 slices"; exit 1; }
  "$bin" export "$work/job/results.sqlite" --csv --no-timings >"$work/slurm.csv"
  "$bin" export "$work/local.sqlite" --csv --no-timings >"$work/local.csv"
  if ! diff -u "$work/local.csv" "$work/slurm.csv"; then
    echo "FAIL: Slurm and local rows differ"
    exit 1
  fi
  echo "slurm_campaign_test: Slurm rows identical to the local pool's"
}

if [[ ${1:-} == --inner ]]; then
  shift
  bin=$1 campaign=$2 work=$3
  inner
  exit
fi
mkdir -p "$work"
exec "$here/scripts/slurm-test-cluster.sh" run "$work/cluster" -- "$0" --inner "$bin" "$campaign" "$work"
