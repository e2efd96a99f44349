# bash completion for the comand programs (comand, comanctl, coman-sim, coman-scenario,
# coman-model, coman-qp, coman-campaign, rt-jitter). Installed once per program as
# <datadir>/bash-completion/completions/<program> (cmake/ComandPackaging.cmake).
#
# Options and subcommands are read from the program's own --help (CLI11's layout: an "Options:"
# and a "Subcommands:" section), so the completion cannot drift from the program. Words that are
# not options complete as files; comanctl's `log-level` and `--log-level` complete the levels.

# Prints the options and subcommands `--help` lists for "$@" (the program and subcommand path).
_comand_help_words() {
    "$@" --help 2>/dev/null | awk '
        /^[A-Za-z][A-Za-z ]*:$/ { section = $0; next }
        section == "Options:" && /^  +-/ {
            n = split($1, names, ",")
            for (i = 1; i <= n; i++) { sub(/=.*/, "", names[i]); if (names[i] ~ /^-/) print names[i] }
            next
        }
        section == "Subcommands:" && /^  +[a-z]/ { print $1 }
    '
}

_comand_complete() {
    local cur prev words cword
    if declare -F _init_completion >/dev/null 2>&1; then
        _init_completion || return
    else
        cur=${COMP_WORDS[COMP_CWORD]}
        prev=${COMP_WORDS[COMP_CWORD - 1]}
        words=("${COMP_WORDS[@]}")
        cword=$COMP_CWORD
    fi
    local program=${words[0]}
    local levels="trace debug info warn error critical off"
    case $prev in
        --log-level | log-level)
            COMPREPLY=($(compgen -W "$levels" -- "$cur"))
            return
            ;;
    esac
    # The subcommand path typed so far: every earlier word that --help lists as a subcommand.
    local path=("$program") i w list
    for ((i = 1; i < cword; i++)); do
        w=${words[i]}
        [[ $w == -* ]] && continue
        list=$(_comand_help_words "${path[@]}")
        if grep -qx -- "$w" <<<"$list"; then path+=("$w"); fi
    done
    list=$(_comand_help_words "${path[@]}")
    if [[ $cur == -* ]]; then
        COMPREPLY=($(compgen -W "$(grep -- '^-' <<<"$list")" -- "$cur"))
    else
        local subs
        subs=$(grep -v -- '^-' <<<"$list")
        if [[ -n $subs ]]; then
            COMPREPLY=($(compgen -W "$subs" -- "$cur"))
        else
            COMPREPLY=($(compgen -f -- "$cur"))
        fi
    fi
}

complete -F _comand_complete comand comanctl coman-sim coman-scenario coman-model coman-qp coman-campaign coman-view coman-can rt-jitter
