#!/usr/bin/env bash
# Set up the slosh workspace on a bare machine: venv (Python 3.11, 3.12 or 3.13; 3.12 preferred,
# SLOSH_PYTHON overrides), pinned ROS 2 Jazzy wheels, the CMake export fix, and a colcon build
# of ros2_ws/src. Idempotent; each step is skipped when the
# stamp (a hash of its inputs) is unchanged, so a second run takes a few seconds.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

venv="$root/.venv"
stamps="$venv/.slosh-stamps"
ws="$root/ros2_ws"

log() { printf '[setup] %s\n' "$*"; }
die() { printf 'setup: %s\n' "$*" >&2; exit 1; }

# shellcheck source=tools/python.sh
source "$root/tools/python.sh"
mapfile -t supported < <(slosh_python_versions "$root")
[ "${#supported[@]}" -gt 0 ] || die "no requirements/lock-pyX.Y.txt found"
supported_list=${supported[*]}

hash_files() {
    # sha256 over the names and contents of the given files (sorted, NUL-separated input).
    sort -z | xargs -0 -r sha256sum | sha256sum | cut -d' ' -f1
}

stamp_ok() { [ -f "$stamps/$1" ] && [ "$(cat "$stamps/$1")" = "$2" ]; }
stamp_write() { mkdir -p "$stamps" && printf '%s\n' "$2" >"$stamps/$1"; }

full_version() { "$1" -c 'import platform; print(platform.python_version())' 2>/dev/null; }

# 1. The interpreter and the virtual environment. SLOSH_PYTHON (a version such as 3.13, a
#    command or a path) chooses; without it an existing .venv is kept, and a new one takes
#    the first supported version found (3.12, Jazzy's, first).
python_bin=
if [ -n "${SLOSH_PYTHON:-}" ]; then
    python_bin=$(slosh_find_python "$SLOSH_PYTHON") \
        || die "SLOSH_PYTHON=$SLOSH_PYTHON: no such interpreter (not on PATH, not among pyenv's versions); supported: $supported_list"
    version=$(slosh_python_version "$python_bin")
    [ -f "requirements/lock-py$version.txt" ] \
        || die "SLOSH_PYTHON=$SLOSH_PYTHON is Python $version; supported: $supported_list (one per requirements/lock-pyX.Y.txt)"
    if [ -x "$venv/bin/python" ] \
            && [ "$(full_version "$venv/bin/python")" != "$(full_version "$python_bin")" ]; then
        log "replacing .venv (Python $(full_version "$venv/bin/python" || echo '?')) with Python $(full_version "$python_bin") ($python_bin)"
        rm -rf "$venv" "$ws/build" "$ws/install"
    fi
elif [ ! -x "$venv/bin/python" ]; then
    for version in "${supported[@]}"; do
        if python_bin=$(slosh_find_python "$version"); then break; fi
    done
    [ -n "$python_bin" ] \
        || die "none of the supported Pythons ($supported_list) found on PATH or among pyenv's versions; install one or set SLOSH_PYTHON"
fi
if [ ! -x "$venv/bin/python" ]; then
    log "creating $venv with $python_bin (Python $(full_version "$python_bin"))"
    "$python_bin" -m venv "$venv"
fi
touch "$venv/COLCON_IGNORE"
version=$(slosh_python_version "$venv/bin/python") || die "$venv/bin/python does not run; remove .venv"
version_lock="requirements/lock-py$version.txt"
[ -f "$version_lock" ] \
    || die ".venv is Python $version; supported: $supported_list (remove .venv or set SLOSH_PYTHON)"

# 2. The pins: requirements.txt, constrained by the shared lock and this version's. Keyed on
#    those files and the interpreter.
py_version=$("$venv/bin/python" -c 'import sys; print(sys.version)')
pins_key=$( { printf '%s\0' requirements/requirements.txt requirements/lock.txt "$version_lock" \
                  | hash_files;
              echo "$py_version"; } | sha256sum | cut -d' ' -f1)
if ! stamp_ok pins "$pins_key"; then
    log "installing pinned requirements on Python $version (requirements/lock.txt, $version_lock)"
    "$venv/bin/python" -m pip install --disable-pip-version-check --no-input -q \
        -r requirements/requirements.txt -c requirements/lock.txt -c "$version_lock"
    stamp_write pins "$pins_key"
    rm -f "$stamps/build"
fi

# 3. The wheels' CMake exports hard-code the include dirs of the Python they were built on
#    (/opt/python/<tag>/..., <tag> from the wheels' own WHEEL tags, e.g. cp312-cp312).
#    Rewrite them to this venv's, only in the files that still contain them.
mapfile -t stale < <(grep -l '/opt/python/' "$venv"/share/*/cmake/*Export.cmake 2>/dev/null || true)
if [ "${#stale[@]}" -gt 0 ]; then
    build_paths=$("$venv/bin/python" - <<'PY'
import sys
import sysconfig
from importlib.metadata import distributions

import numpy

tags = set()
for dist in distributions():
    if (dist.metadata['Name'] or '').lower().startswith('ros-'):
        for line in (dist.read_text('WHEEL') or '').splitlines():
            key, _, value = line.partition(':')
            if key == 'Tag' and value.strip().startswith('cp'):
                tags.add('-'.join(value.strip().split('-')[:2]))  # e.g. cp312-cp312
ours = 'cp%d%d' % sys.version_info[:2]
if tags != {f'{ours}-{ours}'}:
    sys.exit(f'setup: the ros-* wheels are tagged {sorted(tags)}, this venv is {ours}')
print(f'/opt/python/{ours}-{ours}', '%d.%d' % sys.version_info[:2],
      sysconfig.get_paths()['include'], numpy.get_include())
PY
    ) || exit 1
    read -r build_prefix build_version py_inc np_inc <<<"$build_paths"
    log "rewriting $build_prefix paths in ${#stale[@]} CMake export files"
    sed -i \
        -e "s#$build_prefix/lib/python$build_version/site-packages/numpy/_core/include#$np_inc#g" \
        -e "s#$build_prefix/include/python$build_version#$py_inc#g" \
        "${stale[@]}"
    if grep -l '/opt/python' "${stale[@]}"; then
        die "/opt/python paths remain in the files above"
    fi
fi

# 4. The colcon build. With --symlink-install the Python packages are used in place from
#    the sources (build/<pkg>/<pkg> links to src/<pkg>/<pkg>), so Python files need no
#    rebuild. The key covers everything else: manifests, setup.py/setup.cfg, interface
#    files, data files (a new entry point or data file needs a rebuild).
build_key=$( {
    echo "$pins_key"
    find "$ws/src" \( -name test -o -name __pycache__ -o -name '*.egg-info' \
            -o -name .pytest_cache \) -prune -o -type f \
            ! -name '*.py' ! -name '*.pyc' -print0 | hash_files
    find "$ws/src" -name setup.py -print0 | hash_files
} | sha256sum | cut -d' ' -f1)
if ! stamp_ok build "$build_key" || [ ! -f "$ws/install/setup.bash" ]; then
    log "colcon build (ros2_ws/src -> ros2_ws/install)"
    (
        # shellcheck disable=SC1091
        source "$venv/bin/activate"
        export CMAKE_PREFIX_PATH="$venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
        export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
        export PYTHONDONTWRITEBYTECODE=1
        cd "$root"
        colcon --log-base "$ws/log" build \
            --symlink-install \
            --base-paths "$ws/src" \
            --build-base "$ws/build" \
            --install-base "$ws/install" \
            --event-handlers console_cohesion- summary+ status- \
            --cmake-args -DBUILD_TESTING=OFF "-DPython3_EXECUTABLE=$venv/bin/python" \
                -DCMAKE_BUILD_TYPE=Release
    )
    stamp_write build "$build_key"
fi

# 5. The console scripts: ament_python installs them into install/<pkg>/lib/<pkg>/ (where
#    `ros2 run` looks). Link the slosh-* ones into the venv's bin so they are on PATH.
for script in "$ws"/install/*/lib/*/slosh-*; do
    if [ ! -e "$script" ]; then continue; fi
    ln -sfn "$script" "$venv/bin/$(basename "$script")"
done
for link in "$venv"/bin/slosh-*; do
    if [ -L "$link" ] && [ ! -e "$link" ]; then rm -f "$link"; fi
done

# 6. Compile the numba kernels once (numba caches them in __pycache__), so that no node or
#    test pays for it. numba's cache does not notice changes in functions that a kernel
#    calls from another file, so the whole cache is dropped whenever a kernel source (a
#    package module that imports numba) changes: slosh_testing.kernel_cache keeps their hash
#    in $stamps/kernels, and the test session runs the same check (slosh_testing's plugin).
(
    set +u
    # shellcheck disable=SC1091
    source "$root/env.sh" >/dev/null
    python -m slosh_testing.kernel_cache "$root"
) || die "compiling the numba kernels failed (see above)"

log "ok"
