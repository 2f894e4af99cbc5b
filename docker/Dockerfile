# Build the workspace with colcon on the official ROS 2 Jazzy image and run the demo.
# NOTE: no Docker engine runs on the development machines of this project, so this file
# has not been built there; it follows the layout the colcon test builds.
FROM ros:jazzy
SHELL ["/bin/bash", "-c"]
RUN apt-get update && apt-get install -y --no-install-recommends python3-pip python3-venv \
    python3-dev build-essential \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /ws
COPY requirements.txt /ws/requirements.txt
# PyTorch and the Python-only dependencies; rclpy and messages come from the image.
RUN pip3 install --break-system-packages torch==2.14.1 torchvision==0.29.1 osqp==1.1.3 \
    opencv-python-headless==5.1.0.95 mcap==1.6.0 mcap-ros2-support==0.6.0 rosbags==0.11.9 \
    safetensors==0.8.0 matplotlib==3.11.2 tqdm==4.70.1 scipy mypy==2.4.1
COPY src /ws/src
RUN source /opt/ros/jazzy/setup.bash && colcon build --base-paths src
# the controller's compiled core, inside the installed package (a colcon install copies
# only the .py files; without this step the controller runs its interpreted modules)
RUN source /opt/ros/jazzy/setup.bash && source /ws/install/setup.bash && \
    /ws/install/acc_bringup/lib/acc_bringup/acc mpc native build && \
    /ws/install/acc_bringup/lib/acc_bringup/acc mpc native status
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
CMD source /opt/ros/jazzy/setup.bash && source /ws/install/setup.bash && \
    /ws/install/acc_bringup/lib/acc_bringup/acc run --out /ws/bags/demo
