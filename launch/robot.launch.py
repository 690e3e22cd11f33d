"""Controller and recorder on the robot laptop (the base and the tracker are real).

    ros2 launch accompany_ros robot.launch.py [overlay:=.../amfitrack.yaml]
        [robot_pose_topic:=/vicon/robot/pose] [cmd_vel_stamped:=false]

``overlay`` is a second controller params file on top of the shipped one (e.g. the
AmfiTrack tracker tuning ``config/amfitrack.yaml``, or the lab's ``frames.*``).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    config = PathJoinSubstitution([FindPackageShare("accompany_ros"), "config"])
    return LaunchDescription([
        DeclareLaunchArgument("overlay", default_value=PathJoinSubstitution([config, "controller.yaml"]),
                              description="second controller params file (default: none beyond the shipped one)"),
        DeclareLaunchArgument("robot_pose_topic", default_value="",
                              description="motion-capture robot pose (PoseStamped), '' = odometry"),
        DeclareLaunchArgument("cmd_vel_stamped", default_value="true", description="TwistStamped (false: Twist)"),
        Node(package="accompany_ros", executable="controller", name="controller", output="screen",
             parameters=[PathJoinSubstitution([config, "controller.yaml"]), LaunchConfiguration("overlay"),
                         {"robot_pose_topic": LaunchConfiguration("robot_pose_topic"),
                          "cmd_vel_stamped": ParameterValue(LaunchConfiguration("cmd_vel_stamped"), value_type=bool)}]),
        Node(package="accompany_ros", executable="record", name="record", output="screen",
             parameters=[PathJoinSubstitution([config, "record.yaml"])]),
    ])
