# The demo under compose: the three nodes and the recorder as separate containers on one
# ROS domain (host network), and a scenario service that makes the demo's service calls
# (biped-ros scenario). The log, run.json and the simulator's statistics go to
# BIPED_RUN_DIR on the host. Built and run by make container-test:
#   BIPED_RUN_DIR=$PWD/runs/compose podman-compose -f docker/compose.yaml up \
#       --exit-code-from scenario
# (docker compose should take the same file: not run here, no Docker engine.) Each node
# starts through its installed entry point, lib/<package>/<executable>, with its parameter
# file, as biped-ros launch starts it.
x-node: &node
  image: ${BIPED_IMAGE:-biped:latest}
  network_mode: host
  pid: host                 # Fast DDS's shared memory checks its peers by pid
  environment:
    ROS_DOMAIN_ID: "${BIPED_DOMAIN_ID:-92}"
    ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
  # The host's /dev/shm: Fast DDS's shared-memory transport between the containers (what
  # `ipc: host` gives, which podman-compose does not pass on).
  volumes: ["${BIPED_RUN_DIR:-../runs/compose}:/runs", "/dev/shm:/dev/shm"]

services:
  recorder:
    <<: *node
    command: [ros_ws/install/biped_bringup/lib/biped_bringup/biped_recorder, --ros-args,
              -p, "output:=/runs/run.mcap"]
  controller:
    <<: *node
    command: [ros_ws/install/controller_node/lib/controller_node/controller_node, --ros-args,
              --params-file, controller_node/config/controller_node.yaml]
  gait_manager:
    <<: *node
    command: [ros_ws/install/gait_manager_node/lib/gait_manager_node/gait_manager_node,
              --ros-args, --params-file, gait_manager_node/config/gait_manager_node.yaml]
  sim:
    <<: *node
    # The demo scenario's pause after step 5 and its 20 steps; the scenario service resets it.
    command: [ros_ws/install/biped_sim_node/lib/biped_sim_node/biped_sim_node, --ros-args,
              --params-file, biped_sim_node/config/biped_sim_node.yaml,
              -p, "autostart:=false", -p, "readers:=2", -p, "max_steps:=20",
              -p, "breakpoints:=[5]", -p, "stats_file:=/runs/sim_stats.json"]
  scenario:
    <<: *node
    depends_on: [recorder, controller, gait_manager, sim]
    command: [biped-ros, scenario, ros_ws/src/biped_bringup/config/demo_scenario.yaml,
              --out, /runs]
