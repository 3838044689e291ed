# slosh on a ROS 2 Jazzy installation (apt ROS, not the PyPI wheels of the venv setup).
#   docker build -f docker/Dockerfile -t slosh .
#   docker run --rm -v "$PWD/runs:/slosh/runs" slosh                 # the pour (default)
#   docker run --rm -it slosh ros2 run slosh_tuner tuner              # any other node
FROM ros:jazzy-ros-base-noble

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

ENV DEBIAN_FRONTEND=noninteractive \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

# The ROS side (rclpy, messages, colcon, Fast DDS) comes from apt; python3-venv for the
# pinned numerical dependencies, which go into a venv that sees the system packages.
# The ROS apt repository keeps only the newest build of each package, so apt pins would
# break the build; the Python side is pinned by requirements/lock.txt instead.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        python3-venv \
        python3-pip \
        python3-colcon-common-extensions \
        ros-jazzy-rmw-fastrtps-cpp \
        ros-jazzy-rosidl-default-generators \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /slosh

# Pinned Python dependencies (versions from the project's lock), without the ROS wheels.
COPY requirements/lock.txt requirements/lock.txt
RUN python3 -m venv --system-site-packages /opt/slosh-venv \
    && touch /opt/slosh-venv/COLCON_IGNORE \
    && /opt/slosh-venv/bin/pip install -c requirements/lock.txt \
        numpy scipy matplotlib mcap-ros2-support PyYAML
ENV PATH=/opt/slosh-venv/bin:$PATH

COPY ros2_ws/src ros2_ws/src
RUN . /opt/ros/jazzy/setup.bash \
    && colcon build --base-paths ros2_ws/src --build-base ros2_ws/build \
        --install-base ros2_ws/install --cmake-args -DBUILD_TESTING=OFF \
    && rm -rf ros2_ws/build ros2_ws/log

RUN printf '%s\n' '#!/bin/bash' 'set -e' \
        'source /opt/ros/jazzy/setup.bash' \
        'source /slosh/ros2_ws/install/setup.bash' \
        'exec "$@"' > /slosh/entrypoint.sh \
    && chmod +x /slosh/entrypoint.sh

ENTRYPOINT ["/slosh/entrypoint.sh"]
CMD ["ros2", "run", "slosh_bringup", "pour"]
