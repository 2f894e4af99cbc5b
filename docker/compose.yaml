# The three nodes as services on one DDS domain (host networking for discovery).
# NOTE: not run here (no Docker engine on the development machines).
x-acc: &acc
  build: {context: .., dockerfile: docker/Dockerfile}
  network_mode: host
  environment: {ROS_DOMAIN_ID: "42"}
services:
  perception:
    <<: *acc
    command: bash -c "source /opt/ros/jazzy/setup.bash && source /ws/install/setup.bash && ros2 run acc_perception perception_node --ros-args --params-file /ws/install/acc_perception/share/acc_perception/config/perception.yaml"
  controller:
    <<: *acc
    command: bash -c "source /opt/ros/jazzy/setup.bash && source /ws/install/setup.bash && ros2 run acc_controller controller_node --ros-args --params-file /ws/install/acc_controller/share/acc_controller/config/controller.yaml -p use_sim_time:=true -p lockstep_await_s:=30.0"
  sim:
    <<: *acc
    depends_on: [perception, controller]
    command: bash -c "source /opt/ros/jazzy/setup.bash && source /ws/install/setup.bash && ros2 run acc_sim sim_node --ros-args --params-file /ws/install/acc_sim/share/acc_sim/config/sim.yaml"
  recorder:
    <<: *acc
    command: bash -c "source /opt/ros/jazzy/setup.bash && source /ws/install/setup.bash && ros2 run acc_msgs_py recorder_node --ros-args -p output:=/ws/bags/compose -p use_sim_time:=true"
