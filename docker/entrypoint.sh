#!/bin/bash
# The project's environment (the venv, the ROS wheels' libraries, the workspace), then the
# command: `biped-ros launch ...`, a node's installed entry point, or `biped ...`.
set -e
cd /biped
. tools/env.sh
exec "$@"
