# slosh on the official ROS 2 Jazzy image (Ubuntu 24.04, Python 3.12), set up exactly as
# `make setup` does on Python 3.12: tools/setup.sh creates a venv with the PyPI Jazzy wheels
# pinned by requirements/lock.txt + lock-py3.12.txt (numba included), fixes their CMake
# exports and colcon-builds the workspace. The base image's apt ROS is not on the path of
# slosh's processes: its rclpy and numpy 1.26 would shadow the venv's.
#   docker build -f docker/Dockerfile -t slosh .
#   docker run --rm -v "$PWD/runs:/slosh/runs" slosh                 # the pour (default)
#   docker run --rm -it slosh slosh-tuner                            # any other node
FROM ros:jazzy-ros-base-noble

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

ENV DEBIAN_FRONTEND=noninteractive \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# What tools/setup.sh needs of the system (README: Python with venv, CMake, a C/C++
# compiler). The ROS apt repository keeps only the newest build of each package, so apt
# pins would break the build; the Python side is pinned by the project's locks.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        python3-venv \
        cmake \
        g++ \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /slosh

# The files tools/setup.sh reads, then the setup itself: the same script and locks that
# `make setup` and .ci/run use on Python 3.12 (tests/test_platform.py checks this).
COPY requirements requirements
COPY tools tools
COPY env.sh ./
COPY ros2_ws/src ros2_ws/src
RUN SLOSH_PYTHON=python3.12 bash tools/setup.sh

RUN printf '%s\n' '#!/bin/bash' 'set -e' \
        'source /slosh/env.sh' \
        'exec "$@"' > /slosh/entrypoint.sh \
    && chmod +x /slosh/entrypoint.sh

ENTRYPOINT ["/slosh/entrypoint.sh"]
CMD ["slosh-pour"]
