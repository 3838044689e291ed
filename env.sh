# Project environment. From the repository root, after `make setup`:
#     source env.sh
# Activates .venv, sources the colcon overlay ros2_ws/install/setup.bash, and sets the ROS
# variables (DDS on loopback only). Safe in shells with `set -u` (restored afterwards).
# shellcheck shell=bash

if [ -n "${BASH_SOURCE[0]:-}" ]; then
    SLOSH_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
else
    SLOSH_ROOT=$(pwd)
fi
export SLOSH_ROOT

if [ ! -f "$SLOSH_ROOT/.venv/bin/activate" ]; then
    echo "env.sh: $SLOSH_ROOT/.venv is missing; run 'make setup' first" >&2
    return 1 2>/dev/null || exit 1
fi

# colcon's setup.bash (and venv's activate in old versions) reference unset variables.
case $- in *u*) _slosh_nounset=1; set +u ;; *) _slosh_nounset=0 ;; esac

# shellcheck disable=SC1091
source "$SLOSH_ROOT/.venv/bin/activate"

_slosh_prepend() {  # _slosh_prepend VAR DIR: put DIR first in the path list VAR, once
    local current="${!1:-}"
    case ":$current:" in
        *":$2:"*) ;;
        *) export "$1=$2${current:+:$current}" ;;
    esac
}
_slosh_prepend CMAKE_PREFIX_PATH "$VIRTUAL_ENV"
_slosh_prepend AMENT_PREFIX_PATH "$VIRTUAL_ENV"

if [ -f "$SLOSH_ROOT/ros2_ws/install/setup.bash" ]; then
    # shellcheck disable=SC1091
    source "$SLOSH_ROOT/ros2_ws/install/setup.bash"
else
    echo "env.sh: ros2_ws/install is missing; run 'make setup' to build the workspace" >&2
fi
unset -f _slosh_prepend

export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unset ROS_STATIC_PEERS ROS_LOCALHOST_ONLY
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$SLOSH_ROOT/ros2_ws/log/ros}"
mkdir -p "$ROS_LOG_DIR"

if [ "$_slosh_nounset" = 1 ]; then set -u; fi
unset _slosh_nounset
