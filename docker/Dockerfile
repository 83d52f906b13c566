# The biped gait-transition system on Debian bookworm, set up by the project's own
# `make setup` (the pinned wheels of requirements.txt: no second list of versions here).
#
#   podman build -f docker/Dockerfile -t biped:latest .                 # from the index
#   podman build -v WHEELHOUSE:/wheelhouse:ro -f docker/Dockerfile ...  # offline, from
#                                         # `pip download -r requirements.txt -d WHEELHOUSE`
#
# BASE is debian:bookworm-slim where a registry is reachable; `make container-test` tags
# an image it imports from debootstrap with that name where none is.
ARG BASE=debian:bookworm-slim
FROM ${BASE}
# make container-test removes the project's images a rebuild left untagged, by this label.
LABEL org.biped-gait-transitions.image="biped"

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3.11 python3.11-venv python3.11-dev make cmake g++ ca-certificates \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /biped
COPY . .
# From the wheelhouse mounted at /wheelhouse when there is one, else from the index.
RUN if [ -n "$(ls -A /wheelhouse 2>/dev/null)" ]; then \
        export PIP_NO_INDEX=1 PIP_FIND_LINKS=/wheelhouse; fi; \
    make setup PYTHON=python3.11 && rm -rf ros_ws/log /root/.cache

ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
ENTRYPOINT ["/biped/docker/entrypoint.sh"]
CMD ["biped-ros", "launch", "--scenario", "ros_ws/src/biped_bringup/config/demo_scenario.yaml", "--out", "/runs/demo", "--report"]
