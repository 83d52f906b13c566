# The three nodes and the recorder as separate services on one ROS domain.
# Untested here: the development machines have no Docker engine (see README).
#   docker compose -f docker/compose.yaml up --build
x-node: &node
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: biped-gait-transition:latest
  network_mode: host
  ipc: host
  environment:
    ROS_DOMAIN_ID: "7"
    ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST

services:
  recorder:
    <<: *node
    command: ["ros2", "run", "biped_bringup", "biped_recorder", "--ros-args",
              "-p", "output:=/runs/run.mcap"]
    volumes: ["../runs:/runs"]
  controller:
    <<: *node
    command: ["ros2", "run", "controller_node", "controller_node"]
  gait_manager:
    <<: *node
    command: ["ros2", "run", "gait_manager_node", "gait_manager_node"]
  sim:
    <<: *node
    depends_on: [recorder, controller, gait_manager]
    # Waits up to 60 s for the controller's first torque, so start-up order does not matter.
    command: ["ros2", "run", "biped_sim_node", "biped_sim_node", "--ros-args",
              "-p", "lockstep_timeout:=60.0", "-p", "max_steps:=20"]
