#!/usr/bin/env bash
# The bash completion (packaging/bash-completion/comand-tools.bash) completes subcommands and
# options from the built programs' --help.
#   completion_test.sh BIN_DIR COMPLETION_SCRIPT
set -euo pipefail
export PATH="$1:$PATH"
# shellcheck source=/dev/null
source "$2"
fail() { echo "FAIL: $*" >&2; exit 1; }
complete_words() {  # complete_words WORD... : completes the last word
  COMP_WORDS=("$@")
  COMP_CWORD=$(($# - 1))
  COMPREPLY=()
  _comand_complete
  echo "${COMPREPLY[*]}"
}
[[ $(complete_words comanctl wa) == walk ]] || fail "comanctl wa -> '$(complete_words comanctl wa)'"
[[ $(complete_words comanctl gains s) == "set save" ]] || fail "comanctl gains s -> '$(complete_words comanctl gains s)'"
[[ $(complete_words comanctl --so) == --socket ]] || fail "comanctl --so -> '$(complete_words comanctl --so)'"
[[ $(complete_words comanctl walk --v) == "--vx --vy" ]] || fail "comanctl walk --v -> '$(complete_words comanctl walk --v)'"
[[ $(complete_words comanctl log-level w) == warn ]] || fail "comanctl log-level w -> '$(complete_words comanctl log-level w)'"
[[ $(complete_words comand --jit) == --jitter-report ]] || fail "comand --jit -> '$(complete_words comand --jit)'"
[[ $(complete_words coman-model d) == dynamics ]] || fail "coman-model d -> '$(complete_words coman-model d)'"
[[ $(complete_words coman-campaign ex) == export ]] || fail "coman-campaign ex -> '$(complete_words coman-campaign ex)'"
[[ $(complete_words coman-view --export-m) == --export-mcap ]] || fail "coman-view --export-m -> '$(complete_words coman-view --export-m)'"
[[ $(complete_words coman-scenario --log-d) == --log-decimation ]] || fail "coman-scenario --log-d -> '$(complete_words coman-scenario --log-d)'"
# Every installed program is registered with `complete` by this file (bash-completion loads
# completions/<program>, which is this file, and then needs the program registered).
[[ $(complete_words coman-can sc) == scan ]] || fail "coman-can sc -> '$(complete_words coman-can sc)'"
for t in comand comanctl coman-sim coman-scenario coman-model coman-qp coman-campaign coman-view rt-jitter; do
  [[ -x $1/$t ]] || fail "$t is not a built program in $1"
  complete -p "$t" 2>/dev/null | grep -q _comand_complete || fail "$t is not registered with complete"
  [[ $(complete_words "$t" --vers) == --version ]] || fail "$t --vers -> '$(complete_words "$t" --vers)'"
done
# ... and no built program is left out.
for exe in "$1"/coman* "$1"/rt-jitter; do
  t=$(basename "$exe")
  complete -p "$t" 2>/dev/null | grep -q _comand_complete || fail "built program $t has no completion"
done
echo "completion test: ok"
