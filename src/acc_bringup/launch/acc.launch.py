"""Launch the ACC graph on a full ROS 2 install: ros2 launch acc_bringup acc.launch.py

Starts sim_node, perception_node and controller_node with the packages' parameter
files (the simulator in lockstep with the paper's step scenario). On a vehicle, launch
only perception_node and controller_node and remap the camera and odometry topics, e.g.
``remappings=[('/camera/left/image_raw', '/sensors/front_left/image')]``.
"""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from acc_bringup.modes import graph_parameters


def _config(package: str, name: str) -> str:
    return os.path.join(get_package_share_directory(package), 'config', name)


def generate_launch_description() -> LaunchDescription:
    """The three nodes of the closed loop (add a recorder with ros2 bag record -a)."""
    scenario = LaunchConfiguration('scenario')
    # the same lockstep settings acc run uses (lossless sensor subscriptions, one command
    # per control tick, the simulator's clock)
    modes = graph_parameters('lockstep')
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='step',
                              description='shipped scenario name or scenario YAML path'),
        Node(package='acc_perception', executable='perception_node', name='perception_node',
             parameters=[_config('acc_perception', 'perception.yaml'),
                         modes['perception_node']], output='screen'),
        Node(package='acc_controller', executable='controller_node', name='controller_node',
             parameters=[_config('acc_controller', 'controller.yaml'),
                         modes['controller_node']], output='screen'),
        Node(package='acc_sim', executable='sim_node', name='sim_node',
             parameters=[_config('acc_sim', 'sim.yaml'),
                         {'scenario': scenario, **modes['sim_node']}],
             output='screen'),
    ])
