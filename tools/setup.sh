#!/usr/bin/env bash
# Set up the slosh workspace on a bare machine: venv, pinned ROS 2 Jazzy wheels, the CMake
# export fix, and a colcon build of ros2_ws/src. Idempotent; each step is skipped when the
# stamp (a hash of its inputs) is unchanged, so a second run takes a few seconds.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

venv="$root/.venv"
stamps="$venv/.slosh-stamps"
python_bin=${SLOSH_PYTHON:-python3.11}
ws="$root/ros2_ws"

log() { printf '[setup] %s\n' "$*"; }

hash_files() {
    # sha256 over the names and contents of the given files (sorted, NUL-separated input).
    sort -z | xargs -0 -r sha256sum | sha256sum | cut -d' ' -f1
}

stamp_ok() { [ -f "$stamps/$1" ] && [ "$(cat "$stamps/$1")" = "$2" ]; }
stamp_write() { mkdir -p "$stamps" && printf '%s\n' "$2" >"$stamps/$1"; }

# 1. The virtual environment.
if [ ! -x "$venv/bin/python" ]; then
    command -v "$python_bin" >/dev/null || { echo "setup: $python_bin not found" >&2; exit 1; }
    log "creating $venv with $python_bin"
    "$python_bin" -m venv "$venv"
fi
touch "$venv/COLCON_IGNORE"

# 2. The pins. Keyed on the requirement files and the interpreter.
py_version=$("$venv/bin/python" -c 'import sys; print(sys.version)')
pins_key=$( { printf '%s\0' requirements/requirements.txt requirements/lock.txt | hash_files;
              echo "$py_version"; } | sha256sum | cut -d' ' -f1)
if ! stamp_ok pins "$pins_key"; then
    log "installing pinned requirements (requirements/lock.txt)"
    "$venv/bin/python" -m pip install --disable-pip-version-check --no-input -q \
        -r requirements/requirements.txt -c requirements/lock.txt
    stamp_write pins "$pins_key"
    rm -f "$stamps/build"
fi

# 3. The wheels' CMake exports hard-code the include dirs of the build machine's Python.
#    Rewrite them to this venv's, only in the files that still contain them.
mapfile -t stale < <(grep -l '/opt/python/cp311-cp311' "$venv"/share/*/cmake/*Export.cmake 2>/dev/null || true)
if [ "${#stale[@]}" -gt 0 ]; then
    read -r py_inc np_inc < <("$venv/bin/python" -c \
        'import sysconfig, numpy; print(sysconfig.get_paths()["include"], numpy.get_include())')
    log "rewriting /opt/python paths in ${#stale[@]} CMake export files"
    sed -i \
        -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#${np_inc}#g" \
        -e "s#/opt/python/cp311-cp311/include/python3.11#${py_inc}#g" \
        "${stale[@]}"
    if grep -l '/opt/python' "${stale[@]}"; then
        echo "setup: /opt/python paths remain in the files above" >&2
        exit 1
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
#    calls from another file, so the whole cache is dropped whenever a kernel source changes.
kernels_key=$(find "$ws/src" -name '*kernel*.py' ! -path '*/build/*' -print0 | hash_files)
if ! stamp_ok kernels "$kernels_key"; then
    log "compiling the numba kernels"
    find "$ws/src" -path '*__pycache__*' \( -name '*.nbi' -o -name '*.nbc' \) -delete
    (
        set +u
        # shellcheck disable=SC1091
        source "$root/env.sh" >/dev/null
        python "$root/tools/warm_numba_cache.py"
    )
    stamp_write kernels "$kernels_key"
fi

log "ok"
