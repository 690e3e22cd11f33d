"""Sim, controller and recorder on the wall clock: the README's three terminals in one.

    ros2 launch accompany_ros sim.launch.py [scenario:=figure8] [source:=amfitrack]
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    config = PathJoinSubstitution([FindPackageShare("accompany_ros"), "config"])
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value="figure8_obstacles",
                              description="shipped scenario name or scenario file"),
        DeclareLaunchArgument("source", default_value="vicon", description="person pose source: vicon | amfitrack"),
        Node(package="accompany_ros", executable="sim", name="sim", output="screen",
             parameters=[PathJoinSubstitution([config, "sim.yaml"]),
                         {"scenario": LaunchConfiguration("scenario"), "source": LaunchConfiguration("source")}]),
        Node(package="accompany_ros", executable="controller", name="controller", output="screen",
             parameters=[PathJoinSubstitution([config, "controller.yaml"])]),
        Node(package="accompany_ros", executable="record", name="record", output="screen",
             parameters=[PathJoinSubstitution([config, "record.yaml"])]),
    ])
