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
for t in comand comanctl coman-sim coman-scenario coman-model coman-qp coman-campaign rt-jitter; do
  [[ $(complete_words "$t" --vers) == --version ]] || fail "$t --vers -> '$(complete_words "$t" --vers)'"
done
echo "completion test: ok"
