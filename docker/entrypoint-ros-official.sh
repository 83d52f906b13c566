#!/bin/bash
# Source ROS and the workspace, then run the given command.
set -e
. /opt/ros/jazzy/setup.bash
. /ws/ros_ws/install/setup.bash
exec "$@"
