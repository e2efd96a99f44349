#!/usr/bin/env bash
# help2man --include file (cmake/ComandPackaging.cmake): for a program with subcommands a COMMANDS
# section with each subcommand's own --help (nested ones too), so the man page says what
# `<program> <command> --help` says; and a SEE ALSO section.
#   man-include.sh PROGRAM OUTPUT
set -euo pipefail
program=$1
out=$2
subcommands() {  # the "Subcommands:" entries of `"$@" --help`
  "$@" --help 2>/dev/null | awk '/^[A-Za-z][A-Za-z ]*:$/ { s = $0; next } s == "Subcommands:" && /^  +[a-z]/ { print $1 }'
}
emit() {  # emit WORD...: the help of one command path, then of its subcommands
  local path=("$@")
  if ((${#path[@]} > 1)); then
    printf '.SS "%s"\n' "${path[*]:1}"
    printf '.nf\n'
    "${path[@]}" --help | sed -e 's/\\/\\e/g' -e 's/^\./\\\&./'
    printf '.fi\n'
  fi
  local sub
  for sub in $(subcommands "${path[@]}"); do emit "${path[@]}" "$sub"; done
}
{
  if [[ -n $(subcommands "$program") ]]; then
    printf '[COMMANDS]\n'
    emit "$program"
  fi
  printf '[SEE ALSO]\n'
  printf 'The conventions every comand program follows (exit codes, errors, log format):\n'
  printf '/usr/share/doc/comand/docs/tools.md; deployment: /usr/share/doc/comand/docs/deployment.md.\n'
} >"$out"
