#!/usr/bin/env bash
# The systemd robot-PC test (run-systemd-test.sh) in two ctest steps, so that it uses the CPU the
# rest of the suite leaves idle instead of holding a ctest slot for its whole run
# (docs/robot-pc.md "Status and budget"):
#
#   systemd-test-bg.sh start WORK -- RUN-SYSTEMD-TEST-ARGS...   (ctest daemon_systemd_robot_pc_vm_start)
#       starts run-systemd-test.sh in the background at nice 19 and returns at once. Its guest's
#       clock counts emulated instructions (--clock icount), so however little CPU it gets, the
#       emulated robot misses no deadline; it only takes longer. At nice 19 the kernel gives it
#       what the other tests leave idle (above all the second core while the RUN_SERIAL VM tests
#       run), and it takes almost nothing from those timing-sensitive tests.
#   systemd-test-bg.sh wait WORK                                  (ctest daemon_systemd_robot_pc_vm)
#       the last test of the suite: raises the run to its own priority (from now on it has this
#       ctest slot), waits until it has finished (a lock the run holds, no polling), prints its
#       output and exits with its status (0 passed, 1 failed, 77 skipped, the reason printed).
#
# WORK holds run.lock (held by the run for its lifetime), run.pid, run.log (its output) and
# run.rc (its exit status, written before the lock is released). A run still going from an
# aborted earlier ctest is ended first (its processes, found from run.pid).
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
mode=${1:-}
work=${2:-}
[[ ($mode == start || $mode == wait) && -n $work ]] ||
  { echo "usage: $0 start WORK -- ARGS... | $0 wait WORK" >&2; exit 2; }
shift 2
work=$(realpath -m "$work")
fail() { echo "FAIL: $*" >&2; exit 1; }

# The run's processes and threads: its pid and all descendants (recursively), one per line.
tree() {
  local p=$1 c
  [[ -d /proc/$p ]] || return 0
  echo "$p"
  for c in $(cat /proc/"$p"/task/*/children 2>/dev/null); do tree "$c"; done
}

case "$mode" in
  start)
    [[ ${1:-} == -- ]] && shift
    mkdir -p "$work"
    exec 9>"$work/run.lock"
    if ! flock -n 9; then
      old=$(cat "$work/run.pid" 2>/dev/null || true)
      echo "systemd-test-bg.sh: an earlier run (pid ${old:-?}) is still going: ending it"
      [[ -n $old ]] && kill -TERM $(tree "$old") 2>/dev/null || true
      flock -w 120 9 || fail "the earlier run in $work does not end (pid ${old:-?})"
    fi
    rm -f "$work/run.rc" "$work/run.log" "$work/run.pid"
    date +%s >"$work/run.t0"
    # The run inherits fd 9 and with it the lock, which it holds until its last process is gone.
    # No new session (setsid): with the kernel's autogroups a new session would get its own
    # CPU share, and nice 19 would no longer mean "what the others leave idle".
    (
      rc=0
      nice -n 19 timeout -k 30 2600 "$here/run-systemd-test.sh" "$@" >"$work/run.log" 2>&1 </dev/null || rc=$?
      echo "$rc" >"$work/run.rc"
    ) </dev/null >/dev/null 2>&1 &
    echo "$!" >"$work/run.pid"
    echo "systemd-test-bg.sh: started run-systemd-test.sh $* in the background (pid $!, nice 19; output $work/run.log)"
    ;;
  wait)
    [[ -s $work/run.pid ]] || fail "no run was started in $work (the test daemon_systemd_robot_pc_vm_start starts it)"
    pid=$(cat "$work/run.pid")
    mine=$(nice)
    n=0
    for p in $(tree "$pid"); do
      for t in /proc/"$p"/task/*; do renice -n "$mine" -p "${t##*/}" >/dev/null 2>&1 && n=$((n + 1)); done
    done
    t_wait=$(date +%s)
    t0=$(cat "$work/run.t0" 2>/dev/null || echo "$t_wait")
    echo "systemd-test-bg.sh: waiting for the run (pid $pid, started $((t_wait - t0)) s ago; $n threads raised to nice $mine); so far: $(tail -n 1 "$work/run.log" 2>/dev/null | cut -c1-160)"
    exec 9>>"$work/run.lock"
    flock 9
    echo "systemd-test-bg.sh: the run ended $(($(date +%s) - t_wait)) s after this test began ($(($(date +%s) - t0)) s after its start); its output:"
    rc=$(cat "$work/run.rc" 2>/dev/null || true)
    rm -f "$work/run.pid" "$work/run.rc"
    cat "$work/run.log" 2>/dev/null || true
    [[ $rc =~ ^[0-9]+$ ]] || fail "the run ended without an exit status ($work/run.log)"
    ((rc == 124 || rc == 137)) && fail "run-systemd-test.sh did not finish within 2600 s"
    exit "$rc"
    ;;
esac
