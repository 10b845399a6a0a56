"""Start stgnit_predictor with config/predictor.yaml.

    ros2 launch stgnit_ros predictor.launch.py tracks:=/my_tracker/markers map:=/map use_sim_time:=false

Arguments: ``params_file`` (default: the installed config/predictor.yaml),
``tracks`` and ``map`` (topics to remap the node's inputs to), ``use_sim_time``.
Needs the ``launch`` and ``launch_ros`` packages of a ROS 2 install; without
them run the executable directly (``ros2 run stgnit_ros predictor`` or the
venv's ``predictor``) with ``--ros-args``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    default_params = PathJoinSubstitution([FindPackageShare("stgnit_ros"), "config", "predictor.yaml"])
    return LaunchDescription(
        [
            DeclareLaunchArgument("params_file", default_value=default_params, description="node parameters"),
            DeclareLaunchArgument("tracks", default_value="tracks", description="MarkerArray topic of the tracker"),
            DeclareLaunchArgument("map", default_value="map", description="OccupancyGrid topic"),
            DeclareLaunchArgument("use_sim_time", default_value="false", description="use /clock (bag replay)"),
            Node(
                package="stgnit_ros",
                executable="predictor",
                name="stgnit_predictor",
                output="screen",
                parameters=[
                    LaunchConfiguration("params_file"),
                    {"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)},
                ],
                remappings=[("tracks", LaunchConfiguration("tracks")), ("map", LaunchConfiguration("map"))],
            ),
        ]
    )
