# The biped gait-transition system on the official ROS 2 Jazzy image.
# Untested here: the development machines have no Docker engine (see README).
FROM ros:jazzy-ros-base

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-scipy python3-yaml python3-matplotlib \
        ros-jazzy-rmw-fastrtps-cpp \
    && rm -rf /var/lib/apt/lists/*
# Pinocchio, MCAP, Pillow, tqdm and Dask from PyPI, at the versions of requirements.txt.
RUN pip3 install --break-system-packages pin==4.1.0 mcap==1.6.0 mcap-ros2-support==0.6.0 \
        pillow==13.0.0 tqdm==4.70.1 dask==2026.8.0 distributed==2026.8.0 psutil==7.2.2

WORKDIR /ws
COPY ros_ws/src ros_ws/src
COPY biped_sim_node biped_sim_node
COPY controller_node controller_node
COPY gait_manager_node gait_manager_node
RUN . /opt/ros/jazzy/setup.sh && cd ros_ws && \
    colcon build --base-paths src ../biped_sim_node ../controller_node ../gait_manager_node \
        --cmake-args -DBUILD_TESTING=OFF

ENV RMW_IMPLEMENTATION=rmw_fastrtps_cpp
COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "run", "biped_sim_node", "biped_sim_node"]
