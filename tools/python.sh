# The Python versions slosh supports, and how tools/setup.sh and tools/relock.sh find them.
# Sourced, not run. A version is supported when requirements/lock-pyX.Y.txt exists.
# shellcheck shell=bash

# slosh_python_version BIN: print BIN's X.Y, or fail if BIN does not run (a pyenv shim of a
# version that is not selected fails here, too).
slosh_python_version() {
    "$1" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null
}

# slosh_python_versions ROOT: the supported versions, in order of preference: Jazzy's 3.12
# first, then the others, newest first.
slosh_python_versions() {
    local preferred=3.12 lock version
    local -a others=()
    for lock in "$1"/requirements/lock-py*.txt; do
        [ -f "$lock" ] || continue
        version=${lock##*/lock-py}
        version=${version%.txt}
        if [ "$version" = "$preferred" ]; then echo "$preferred"; else others+=("$version"); fi
    done
    if [ "${#others[@]}" -gt 0 ]; then printf '%s\n' "${others[@]}" | sort -V -r; fi
}

# slosh_find_python SPEC: print the path of an interpreter that runs. SPEC is a version
# ("3.12"), a command ("python3.12") or a path. A command is looked up on PATH first, then
# among pyenv's installed versions (pyenv's shims run only the selected version).
slosh_find_python() {
    local spec=$1 command found version pyenv_root candidate
    case $spec in
        [0-9]*) command=python$spec ;;
        *) command=$spec ;;
    esac
    if found=$(command -v "$command" 2>/dev/null) && slosh_python_version "$found" >/dev/null; then
        echo "$found"
        return 0
    fi
    case $command in
        python3.[0-9]*) version=${command#python} ;;
        *) return 1 ;;
    esac
    pyenv_root=$(pyenv root 2>/dev/null || echo "${PYENV_ROOT:-$HOME/.pyenv}")
    while read -r candidate; do
        if [ -n "$candidate" ] && slosh_python_version "$candidate/bin/$command" >/dev/null; then
            echo "$candidate/bin/$command"
            return 0
        fi
    done < <(find "$pyenv_root/versions" -mindepth 1 -maxdepth 1 -name "$version.*" 2>/dev/null \
                 | sort -V -r)
    return 1
}
