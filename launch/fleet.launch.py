"""Start fleet_node and recorder_node (recording every gearbox) with one parameter file.

    ros2 launch gear_dynamics_ros fleet.launch.py [params_file:=/path/to.yaml] [count:=8] \
        [fleet_file:=/path/to/fleet.yaml] [record:=true]

Needs a full ROS 2 install (launch and launch_ros are not on PyPI). The fleet: docs/fleet.md.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory("gear_dynamics_ros"), "config", "paper.yaml")
    params_file = LaunchConfiguration("params_file")
    count = ParameterValue(LaunchConfiguration("count"), value_type=int)
    fleet_file = ParameterValue(LaunchConfiguration("fleet_file"), value_type=str)
    record = ParameterValue(LaunchConfiguration("record"), value_type=bool)
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="ROS 2 parameter file: its sim_node block is every gearbox's base"),
        DeclareLaunchArgument("count", default_value="4", description="gearboxes (copies of the base)"),
        DeclareLaunchArgument("fleet_file", default_value="",
                              description="a fleet file instead of count copies (docs/fleet.md)"),
        DeclareLaunchArgument("record", default_value="true",
                              description="recorder_node records every gearbox's topics to MCAP"),
        # fleet_node reads the file's sim_node block itself: each gearbox is a sim_node in its namespace
        Node(package="gear_dynamics_ros", executable="fleet_node", name="fleet_node", output="screen",
             parameters=[params_file, {"count": count, "fleet_file": fleet_file}]),
        Node(package="gear_dynamics_ros", executable="recorder_node", name="recorder_node", output="screen",
             parameters=[params_file, {"record": record, "namespaces": ["gearbox_*"]}]),
    ])
