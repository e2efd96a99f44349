#!/bin/bash
# Runs inside the robot-PC VM (scripts/vm/run-systemd-test.sh) after systemd booted it: checks, as
# an engineer would at the robot PC, what systemd, systemd-networkd, coman-sim.service and
# comand.service did on their own, then commands the robot with comanctl as a user of the comand
# group, stops the daemon while walking, stalls it (SIGSTOP) for systemd's watchdog and reloads
# its gains. One line per check on /dev/ttyS1: "CHECK <name> PASS|FAIL <detail>"; the host asserts
# that every expected check passed. Every wait polls state (comanctl, systemctl, the journal) and
# is bounded: in control cycles (simulated time) where the daemon runs, else in guest seconds; a
# wait that gives up says so on the results port ("WAIT ... gave up ..."). No `journalctl -f`
# (runs 11 and 12 hung in such a wait, docs/robot-pc.md), never a fixed sleep as synchronisation.
# Every process started here costs emulated CPU that comand and coman-sim need (and host CPU: the
# VM's cost is the instructions it executes, docs/robot-pc.md "Budget"), so the checks start few.
set -u
ETC=@ETC@
BIN=@BINDIR@
OUT=/dev/ttyS1
export SYSTEMD_PAGER= SYSTEMD_COLORS=0

say() { echo "$*" >"$OUT"; echo "$*"; }
pass() { say "CHECK $1 PASS ${2:-}"; }
failc() {
  say "CHECK $1 FAIL ${2:-}"
  journalctl -b --no-pager -o short-monotonic -u comand | grep -E 'supervisor|hal:|shutdown|error|warn|Watchdog' | tail -n 15 >"$OUT"
}
check() {  # check NAME DETAIL CMD...
  local name=$1 detail=$2
  shift 2
  if "$@"; then pass "$name" "$detail"; else failc "$name" "$detail"; fi
}
# until_true BOUND_S CMD...: polls CMD every POLL_S (0.5) s until it succeeds; false after BOUND_S.
# Says so on the results port when it gives up (a bounded wait, never a hang).
until_true() {
  local bound=$1 t0=$SECONDS
  shift
  until "$@"; do
    ((SECONDS - t0 >= bound)) && { say "WAIT gave up after $bound s (guest): $*"; return 1; }
    sleep "${POLL_S:-0.5}"
  done
}
# The journal's position now (the cursor of its last entry), for jlog_after.
jcursor() { journalctl -q -n 1 --show-cursor -o cat 2>/dev/null | sed -n 's/^-- cursor: //p'; }
# jlog_after CURSOR UNIT ERE: UNIT's first journal line after CURSOR that matches ERE (false if none).
jlog_after() { journalctl -q --no-pager -o cat -u "$2" --after-cursor="$1" 2>/dev/null | grep -m1 -E -- "$3"; }
prop() { systemctl show -p "$2" --value "$1"; }
unit_active() { [[ $(prop "$1" ActiveState) == active ]]; }
# comanctl as user alice (member of the comand group).
ctl() { as_user alice "$BIN/comanctl" "$@"; }
# A login's credentials (uid, primary group, supplementary groups from /etc/group), without PAM.
as_user() { local u=$1; shift; setpriv --reuid="$u" --regid="$(id -g "$u")" --init-groups -- "$@"; }
json_field() { sed -n "s/^ *\"$1\": *\"\{0,1\}\([^\",]*\)\"\{0,1\},\{0,1\}$/\1/p" | head -n1; }
# A top-level field of `comanctl --json status` (one comanctl, parsed in the shell).
status_field() {
  local out
  out=$(ctl --json status 2>/dev/null) || return 1
  [[ $out =~ $'\n'\ *\"$1\":\ *\"?([^\",$'\n']*)\"?,?($'\n'|$) ]] && printf '%s' "${BASH_REMATCH[1]}"
}
state() { ctl --json status 2>/dev/null | json_field state; }
state_is() { [[ $(state) == "$1" ]]; }
cycle() { status_field cycle; }
# wait_state STATE MAX_CYCLES: polls comanctl (every 0.25 s of guest time, one comanctl each)
# until the supervisor is in STATE. Gives up at once in damping or estop, after MAX_CYCLES control
# cycles (simulated ms) without reaching it, or after 120 guest seconds in which the daemon does
# not answer or its cycle count does not advance; says which.
wait_state() {
  local want=$1 max=$2 out st c c0="" c_last="" t_seen=$SECONDS
  while :; do
    out=$(ctl --json status 2>/dev/null)
    st=$(json_field state <<<"$out")
    c=$(json_field cycle <<<"$out")
    [[ $st == "$want" ]] && return 0
    [[ $st == damping || $st == estop ]] && { say "WAIT state $st while waiting for $want"; return 1; }
    if [[ -n $c ]]; then
      [[ -n $c0 ]] || c0=$c
      ((c - c0 > max)) && { say "WAIT no $want within $max cycles (state $st, cycle $c0 -> $c)"; return 1; }
      [[ $c == "$c_last" ]] || t_seen=$SECONDS
      c_last=$c
    fi
    ((SECONDS - t_seen >= 120)) && { say "WAIT no $want: no advancing daemon for 120 s (state ${st:-?}, cycle ${c:-?})"; return 1; }
    sleep 0.25
  done
}
cycles_at_least() { local c; c=$(cycle); [[ -n $c ]] && ((c >= $1)); }
# wait_cycles N: polls (every 0.25 s of guest time) until the daemon has run N more control cycles
# (N ms of simulated time: period_s 0.001, coman-sim steps the physics once per SYNC).
wait_cycles() { local c0; c0=$(cycle) && [[ -n $c0 ]] && POLL_S=0.25 until_true 600 cycles_at_least $((c0 + $1)); }
status_text_state() { prop comand StatusText | cut -d' ' -f1 | tr -d ','; }
status_follows() { local s; s=$(state); [[ -n $s && $(status_text_state) == "$s" ]]; }
journal_has() { journalctl -b --no-pager -o cat -u "$1" | grep -q -- "$2"; }
mono_us() { prop "$1" "$2"; }

say "VMTEST START $(uname -r)"
t_begin=$SECONDS

# --- boot ---------------------------------------------------------------------------------------
# Bounded (guest seconds): a boot that never settles fails the boot check instead of hanging.
sysstate=$(timeout 600 systemctl is-system-running --wait 2>/dev/null)
failed_units=$(systemctl list-units --failed --plain --no-legend | awk '{print $1}' | tr '\n' ' ')
# The checks themselves are still running ("starting" is this oneshot), so running or degraded.
check boot "system ${sysstate:-?}; pid 1 $(cat /proc/1/comm); failed: ${failed_units:-none}" \
  test "$(cat /proc/1/comm)" = systemd -a -z "$failed_units"

# --- CAN links from networkd ---------------------------------------------------------------------
# vcan0..4 "configured" in networkctl, UP with MTU 72 in ip (one call of each for all five).
vcan_ok() {
  local nl il i
  nl=$(networkctl list --no-legend 2>/dev/null) && il=$(ip -o link show 2>/dev/null) || return 1
  for i in 0 1 2 3 4; do
    [[ $nl =~ (^|$'\n')\ *[0-9]+\ +vcan$i\ +[^\ ]+\ +[^\ ]+\ +configured($|$'\n'|\ ) ]] || return 1
    [[ $il =~ (^|$'\n')[0-9]+:\ vcan$i:\ \<[^\>]*,UP[,\>][^$'\n']*\ mtu\ 72\  ]] || return 1
  done
}
until_true 60 vcan_ok
check vcan_networkd "$(networkctl list --no-legend 'vcan*' | awk '{print $2 ":" $5}' | tr '\n' ' ')" vcan_ok

# --- services -----------------------------------------------------------------------------------
until_true 600 unit_active comand
check units_active "coman-sim $(prop coman-sim ActiveState), comand $(prop comand ActiveState), restarts $(prop comand NRestarts)" \
  test "$(prop coman-sim ActiveState)" = active -a "$(prop comand ActiveState)" = active -a "$(prop comand NRestarts)" = 0
sim_up=$(mono_us coman-sim ActiveEnterTimestampMonotonic)
comand_exec=$(mono_us comand ExecMainStartTimestampMonotonic)
networkd_up=$(mono_us systemd-networkd ActiveEnterTimestampMonotonic)
sim_exec=$(mono_us coman-sim ExecMainStartTimestampMonotonic)
check unit_order "networkd active ${networkd_up} us, coman-sim started ${sim_exec} us / active ${sim_up} us, comand started ${comand_exec} us" \
  test "$networkd_up" -gt 0 -a "$networkd_up" -le "$sim_exec" -a "$sim_up" -gt 0 -a "$sim_up" -le "$comand_exec"

# READY=1 (the unit turning active) after the drive check: the drives' line precedes the daemon's
# "running" line in its own stream, and systemd's "Started" (on READY) comes after the drives' line.
ready_order() {
  journalctl -b --no-pager -o short-monotonic -u comand \
    | awk '/drives in Operation Enabled/ && !d { d = NR } /Started comand/ && !s { s = NR } /comand: running/ && !r { r = NR }
           END { exit !(d > 0 && s > d && r > d) }'
}
check ready_after_drives "$(journalctl -b --no-pager -o cat -u comand | grep -m1 'drives in Operation Enabled')" ready_order

# --- users --------------------------------------------------------------------------------------
getent group comand >/dev/null && useradd -m -s /bin/bash -G comand alice && useradd -m -s /bin/bash bob
out_alice=$(ctl status 2>&1)
rc_alice=$?
out_bob=$(as_user bob "$BIN/comanctl" status 2>&1)
rc_bob=$?
check group_allowed "alice (groups $(id -Gn alice | tr ' ' ,)): rc $rc_alice" test "$rc_alice" -eq 0
check outsider_refused "bob (groups $(id -Gn bob | tr ' ' ,)): rc $rc_bob: $(echo "$out_bob" | head -n1)" \
  test "$rc_bob" -ne 0 -a -n "$(echo "$out_bob" | grep -i 'permission\|denied\|refused\|not allowed')"

journald_ok() { journal_has comand "comand: running" && journal_has coman-sim "coman-sim ready"; }
check journald "comand $(journalctl -b -u comand -o cat | wc -l) lines, coman-sim $(journalctl -b -u coman-sim -o cat | wc -l) lines" \
  journald_ok

# --- hardening as applied -------------------------------------------------------------------------
pid=$(prop comand MainPID)
[[ $pid -gt 0 ]] || pid=self-missing
caps=$(sed -n 's/^CapEff:\t*//p' "/proc/$pid/status")
nnp=$(sed -n 's/^NoNewPrivs:\t*//p' "/proc/$pid/status")
seccomp=$(sed -n 's/^Seccomp:\t*//p' "/proc/$pid/status")
usr_ro=$(awk '$5 == "/usr" { u = $6 } $5 == "/" { r = $6 } END { print (u != "" ? u : r) }' "/proc/$pid/mountinfo")
hardening_ok() {
  # CapEff exactly CAP_IPC_LOCK (14) and CAP_SYS_NICE (23); NoNewPrivs; seccomp filter; /usr read-only.
  [[ $caps == 0000000000804000 && $nnp == 1 && $seccomp == 2 && $usr_ro == ro* && $(stat -c %U "/proc/$pid") == comand ]] &&
    ! journalctl -b -u comand -o cat | grep -q 'mlockall skipped'
}
check hardening "CapEff $caps NoNewPrivs $nnp Seccomp $seccomp /usr $usr_ro user $(stat -c %U "/proc/$pid")" hardening_ok

# --- engineer's session: reset, walk, gains, stop -----------------------------------------------
status_seen=""
status_ok=1
seen() { if POLL_S=0.25 until_true 30 status_follows; then status_seen+="$(status_text_state) "; else status_ok=0; status_seen+="($(state)/$(prop comand StatusText)) "; fi; }
seen
# Arm after 200 cycles, as tests/daemon/test_hil_vcan.cpp does (a VM stall in the very first cycles
# leaves the controller without measured positions; see there).
POLL_S=0.25 until_true 300 cycles_at_least 200
ctl reset >/dev/null && wait_state standing 5000
seen
# One simulated second of standing before the walk (the gantry lets go at the end of the arming
# ramp), as tests/daemon/test_hil_vcan.cpp does.
wait_cycles 1000
ctl walk --vx 0.2 >/dev/null
rc_walk=$?
((rc_walk == 0)) && wait_state walking 2000
walking=$(state)
seen
# The gains are set while it walks; then it must still be walking one simulated second after the
# walk began.
c_walk=$(cycle)
ctl gains set wbc.w_sigma=1200 >/dev/null
rc_set=$?
got=$(ctl --json gains get wbc.w_sigma | json_field value)
st_set=$(state)
POLL_S=0.25 until_true 600 cycles_at_least $((c_walk + 1000))
st_walk=$(state)
check walk "walk rc $rc_walk, state $walking, then $st_walk after 1 s simulated (cycles $c_walk -> $(cycle))" \
  test "$rc_walk" -eq 0 -a "$walking" = walking -a "$st_walk" = walking
check gains_set "gains set rc $rc_set, wbc.w_sigma now $got, state $st_set" \
  test "$rc_set" -eq 0 -a "${got%.0}" = 1200 -a "$st_set" = walking

ctl stop >/dev/null
rc_stop=$?
((rc_stop == 0)) && wait_state standing 10000
seen
check stop_command "stop rc $rc_stop, state $(state)" test "$rc_stop" -eq 0 -a "$(state)" = standing
check status_follows "STATUS= = comanctl state at each step: $status_seen" test "$status_ok" -eq 1 -a "${status_seen#* }" = "standing walking standing "

# --- systemctl reload: re-reads the gains file ---------------------------------------------------
sed -i 's/^  w_sigma: [0-9.e+]*/  w_sigma: 900/' "$ETC/gains.yaml"
systemctl reload comand
rc_reload=$?
got=$(ctl --json gains get wbc.w_sigma | json_field value)
check reload "reload rc $rc_reload, wbc.w_sigma $got after editing $ETC/gains.yaml" test "$rc_reload" -eq 0 -a "${got%.0}" = 900


# --- watchdog: SIGSTOP stalls the RT loop; systemd kills and restarts the daemon -----------------
# From standing (after the stop above). First the robot goes back on its gantry, as in a lab before
# a restart drill: SIGUSR2 makes coman-sim hold it where it stands from the next SYNC until the
# master arms anew (docs/deployment.md, "HIL on one machine"). Without it the restarted daemon's
# zero-torque cycles in `ready` let the simulated robot sag, and whether the arming catches it
# depends on how soon `comanctl reset` comes (docs/robot-pc.md, run 8).
released0=$(journalctl -b -u coman-sim -o cat | grep -c 'hold released after')
cur=$(jcursor)
systemctl kill --kill-who=main -s SIGUSR2 coman-sim
rehold_logged() { rehold_line=$(jlog_after "$cur" coman-sim 'hold engaged again'); }
rehold_line=""
until_true 120 rehold_logged
# The buses meanwhile: every drive's EMCY frames (COB-ID 0x81..0xFF) and the NMT commands (0x000).
restarts0=$(prop comand NRestarts)
wd0=$(journalctl -b -u comand -o cat | grep -c 'Watchdog timeout')
old_pid=$(prop comand MainPID)
cpu_comand1=$(prop comand CPUUsageNSec)
candump -L any,080:780,000:7FF >/tmp/emcy.log 2>/dev/null &
dump_pid=$!
kill -STOP "$old_pid"
stall_at=$(date +%s.%N)
# systemd's watchdog kill and restart: polled (NRestarts up and the unit active again), as in
# runs 9 and 10 (runs 11 and 12 waited here with `journalctl -f` and hung; docs/robot-pc.md,
# "The hang of runs 11 and 12").
restarted() { (($(prop comand NRestarts) > restarts0)) && unit_active comand; }
POLL_S=0.5 until_true 600 restarted
new_pid=$(prop comand MainPID)
restarts1=$(prop comand NRestarts)
wd=$(journalctl -b -u comand -o cat | grep -c 'Watchdog timeout')
why=$(journalctl -b -u comand -o cat | grep -E 'Watchdog timeout|Main process exited|Failed with result' | tail -n 3 | tr '\n' ';')
check watchdog_restart "pid $old_pid -> $new_pid, NRestarts $restarts0 -> $restarts1, watchdog timeouts in journal: $wd0 -> $wd; $why" \
  test "$new_pid" != "$old_pid" -a "$wd" -eq $((wd0 + 1)) -a "$restarts1" -eq $((restarts0 + 1))
kill "$dump_pid"
wait "$dump_pid" 2>/dev/null
# Drives in Fault on their own (EMCY 0x8250 RPDO timeout / 0x8130 heartbeat) after the stall and
# before the restarted daemon's first NMT command. candump -L: "(secs.usecs) iface ID#DATA" or,
# for CAN FD, "ID##<flags>DATA".
drives=$(grep -c 'node: *[0-9]*, gear_ratio' "$ETC/bus_plan.yaml")
declare -A faulted=()
while read -r ts _ frame; do
  ts=${ts//[()]/}
  [[ ${ts%.*} -lt ${stall_at%.*} ]] && continue
  id=$((16#${frame%%#*}))
  data=${frame##*#}
  [[ $frame == *##* ]] && data=${data:1}
  ((id == 0)) && break
  if ((id >= 0x81 && id <= 0xFF)) && [[ ${data:0:4} == 5082 || ${data:0:4} == 3081 ]]; then faulted[$id]=1; fi
done </tmp/emcy.log
safe=${#faulted[@]}
check drives_safe_while_down "$safe of $drives drives sent a fault EMCY before the restarted daemon's NMT reset" test "$safe" -eq "$drives"

# The restarted daemon booted the faulted drives again and waits in ready for `comanctl reset`:
# it never resumes by itself. The robot hangs on the gantry (SIGUSR2 above) until the reset's
# arming has ramped the torque up, then coman-sim lets it go (a second "hold released" line).
# Polled, as in runs 9 and 10.
POLL_S=0.5 until_true 300 state_is ready
st_before=$(state)
held_before=$(journalctl -b -u coman-sim -o cat | grep -c 'hold released after')
ctl reset >/dev/null
rc_reset=$?
standing_or_down() { local st; st=$(state); [[ $st == standing || $st == damping || $st == estop ]]; }
POLL_S=0.5 until_true 300 standing_or_down
released_again() { (($(journalctl -b -u coman-sim -o cat | grep -c 'hold released after') > released0)); }
POLL_S=0.5 until_true 60 released_again
released1=$(journalctl -b -u coman-sim -o cat | grep -c 'hold released after')
check restarted_standing "gantry: ${rehold_line:-no re-hold line}; before reset: $st_before, hold releases $released0 -> $held_before; reset rc $rc_reset, then $(state), fault $(ctl --json status | json_field fault), hold releases $released1" \
  test -n "$rehold_line" -a "$held_before" = "$released0" -a "$released1" -eq $((released0 + 1)) \
       -a "$st_before" = ready -a "$rc_reset" -eq 0 -a "$(state)" = standing

# --- systemctl stop while walking: a controlled stop ---------------------------------------------
wait_cycles 1000
ctl walk --vx 0.2 >/dev/null && wait_state walking 2000 && wait_cycles 500
was=$(state)
cpu_comand2=$(prop comand CPUUsageNSec)
stop_from=$(journalctl -b -u comand -o cat | wc -l)
restarts2=$(prop comand NRestarts)
systemctl stop comand
rc_sysstop=$?
result=$(prop comand Result)
code=$(prop comand ExecMainStatus)
shutdown_log=$(journalctl -b -u comand -o cat | tail -n +"$((stop_from + 1))" | grep -E 'supervisor:|shutdown:' | tr '\n' ';')
controlled() {
  [[ $was == walking && $rc_sysstop -eq 0 && $result == success && $code == 0 ]] &&
    echo "$shutdown_log" | grep -q 'walking -> standing' && echo "$shutdown_log" | grep -q 'shutdown: done'
}
check systemctl_stop_walking "from $was: rc $rc_sysstop, Result $result, exit $code; $shutdown_log" controlled

# --- systemctl start after the stop: the drives the stop disabled are booted again -------------
# NRestarts counts the automatic restarts since the last manual start, so systemd resets it to 0
# on `systemctl start` (seen: 1 -> 0); that the start needed no automatic restart is: NRestarts 0
# and no new "Scheduled restart job" line in the journal.
sched0=$(journalctl -b -u comand -o cat | grep -c 'Scheduled restart job')
systemctl start comand
rc_start=$?
POLL_S=0.25 until_true 300 cycles_at_least 200
sched1=$(journalctl -b -u comand -o cat | grep -c 'Scheduled restart job')
check start_after_stop "start rc $rc_start, $(prop comand ActiveState), NRestarts $restarts2 before the stop, $(prop comand NRestarts) after the start, scheduled restarts $sched0 -> $sched1, state $(state)" \
  test "$rc_start" -eq 0 -a "$(prop comand ActiveState)" = active -a "$(prop comand NRestarts)" = 0 -a "$sched1" = "$sched0" -a "$(state)" = ready

# Where the guest's CPU went (docs/robot-pc.md "Budget"): per unit (comand per instance: the first
# until the SIGSTOP, the restarted one until systemctl stop, the third), the checks' own
# processes, and the kernel's totals (/proc/stat, clock ticks).
ns_s() { awk -v n="${1:-0}" 'BEGIN { printf "%.1f", n / 1e9 }'; }
say "COST guest s: uptime $(cut -d' ' -f1 /proc/uptime); comand $(ns_s "$cpu_comand1") + $(ns_s "$cpu_comand2") + $(ns_s "$(prop comand CPUUsageNSec)"), coman-sim $(ns_s "$(prop coman-sim CPUUsageNSec)"), checks $(ns_s "$(prop comand-vmtest CPUUsageNSec)"), journald $(ns_s "$(prop systemd-journald CPUUsageNSec)"), init.scope $(ns_s "$(systemctl show -p CPUUsageNSec --value init.scope)"); /proc/stat $(head -n1 /proc/stat)"
say "---- comand exits and restarts (systemd)"
journalctl -b --no-pager -o short-monotonic -u comand | grep -E 'systemd\[1\]|boot failed|critical' | tail -n 40 >"$OUT"
say "---- journal comand"
journalctl -b --no-pager -o short-monotonic -u comand | tail -n 80 >"$OUT"
say "---- journal coman-sim"
journalctl -b --no-pager -o short-monotonic -u coman-sim | tail -n 30 >"$OUT"
say "---- failed units"
systemctl list-units --failed --plain --no-legend >"$OUT"
# The whole journal for the host (run-systemd-test.sh reads it from the disk image with debugfs).
journalctl -b --no-pager -o short-monotonic >/var/log/vmtest-journal.txt
sync
say "VMTEST DONE in $((SECONDS - t_begin)) s"
