# Environment for the project's commands: the venv, the ROS wheels' libraries, and the
# colcon workspace when it has been built. Source it from the repository root:
#     . tools/env.sh
_biped_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
_biped_venv="$_biped_root/.venv"
_biped_site="$_biped_venv/lib/python3.11/site-packages"
export VIRTUAL_ENV="$_biped_venv"
case ":$PATH:" in *":$_biped_venv/bin:"*) ;; *) export PATH="$_biped_venv/bin:$PATH" ;; esac
_biped_libs="$_biped_venv/lib"
for _d in "$_biped_site"/ros_*.libs; do [ -d "$_d" ] && _biped_libs="$_biped_libs:$_d"; done
export LD_LIBRARY_PATH="$_biped_libs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
# The wheels' bootstrap would otherwise re-execute every Python process once.
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
export AMENT_PREFIX_PATH="$_biped_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$_biped_venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export PYTHONNOUSERSITE=1
# Fast DDS for every node however it is started (biped-ros launch, a node's entry point, a
# container of docker/compose.yaml), unless the environment says otherwise: publish from
# the calling thread (one thread hand-off less per message, about 75 us less per lockstep
# round trip here), and the project's writer profile (a 50 ms heartbeat: see the file).
export RMW_FASTRTPS_PUBLICATION_MODE="${RMW_FASTRTPS_PUBLICATION_MODE:-SYNCHRONOUS}"
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_biped_root/ros_ws/src/biped_bringup/config/fastdds_profiles.xml}"
if [ -f "$_biped_root/ros_ws/install/local_setup.sh" ]; then
  COLCON_CURRENT_PREFIX="$_biped_root/ros_ws/install" . "$_biped_root/ros_ws/install/local_setup.sh"
fi
unset _biped_root _biped_venv _biped_site _biped_libs _d
