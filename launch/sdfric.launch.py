"""Plant, controller and monitor with one params file (full ROS 2 installs; `launch` is not on this machine).

    ros2 launch sdfric_ros sdfric.launch.py                                  # point A, sim mode
    ros2 launch sdfric_ros sdfric.launch.py params_file:=/path/point_D.yaml
    ros2 launch sdfric_ros sdfric.launch.py time_mode:=realtime
    ros2 launch sdfric_ros sdfric.launch.py plant:=false                     # a real driver speaks the topics

In sim mode the plant is the /clock source; controller and monitor use_sim_time
(the nodes also derive it from time_mode).  The plant waits for the readers the
controller and the monitor announce (``wait_for_nodes`` of the params file, the
monitor's recorder included) before it publishes sample 0.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    params_file = LaunchConfiguration("params_file")
    time_mode = LaunchConfiguration("time_mode")
    use_sim_time = PythonExpression(["'", time_mode, "' == 'sim'"])
    common = [params_file, {"time_mode": time_mode}]
    return LaunchDescription([
        DeclareLaunchArgument("params_file",
                              default_value=PathJoinSubstitution([FindPackageShare("sdfric_ros"), "config",
                                                                  "sdfric.yaml"]),
                              description="ROS 2 params file shared by the three nodes (/** section)"),
        DeclareLaunchArgument("time_mode", default_value="sim", description="sim | realtime"),
        DeclareLaunchArgument("plant", default_value="true",
                              description="start the simulated plant (false: a real driver provides the topics)"),
        Node(package="sdfric_ros", executable="plant", name="plant", output="screen",
             parameters=common, condition=IfCondition(LaunchConfiguration("plant"))),
        Node(package="sdfric_ros", executable="controller", name="controller", output="screen",
             parameters=[*common, {"use_sim_time": use_sim_time}]),
        Node(package="sdfric_ros", executable="monitor", name="monitor", output="screen",
             parameters=[*common, {"use_sim_time": use_sim_time}]),
    ])
