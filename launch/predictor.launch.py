"""Start stgnit_predictor (a managed node), optionally with RViz.

    ros2 launch stgnit_ros predictor.launch.py
    ros2 launch stgnit_ros predictor.launch.py namespace:=robot1 tracks:=/people_tracker/markers map:=/map rviz:=true
    ros2 launch stgnit_ros predictor.launch.py autostart:=false   # nav2_lifecycle_manager brings it up
    ros2 launch stgnit_ros predictor.launch.py predicted_points:=/local_costmap/people use_sim_time:=true log_level:=debug

Arguments (``ros2 launch stgnit_ros predictor.launch.py --show-args``):

- ``namespace`` (default empty): the node's namespace; its relative topics live in it;
- ``params_file`` (default: the installed ``config/predictor.yaml``): node parameters;
- ``use_sim_time`` (false): follow ``/clock`` (bag replay, simulation);
- ``autostart`` (true): the node configures and activates itself; false leaves it unconfigured for a
  lifecycle manager (``nav2_lifecycle_manager`` or ``ros2 lifecycle set``);
- ``log_level`` (info): the node's log level;
- ``rviz`` (false): also start rviz2 with ``rviz/stgnit.rviz`` (``rviz_config`` for another file);
- ``tracks``, ``tracks_poses``, ``map``: topics the inputs are remapped to; ``predicted_paths``, ``predicted_points``,
  ``predicted_costmap``, ``predicted_people``: topics the outputs are remapped to (relative names resolve in ``namespace``).

``/tf`` and ``/tf_static`` are remapped to ``tf`` and ``tf_static`` (as Nav2's bringup does), so on a
namespaced robot the node reads that robot's transforms.

Needs the ``launch`` and ``launch_ros`` packages of a ROS 2 install; without them run the
executable directly (``ros2 run stgnit_ros predictor`` or the venv's ``predictor``) with ``--ros-args``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

#: (name, default, description) of every launch argument; defaults that name files are filled in below.
ARGUMENTS = [
    ("namespace", "", "namespace of the node (its relative topics live in it)"),
    ("params_file", None, "node parameters (ROS params file)"),
    ("use_sim_time", "false", "use /clock (bag replay, simulation)"),
    ("autostart", "true", "configure and activate at start; false = wait for a lifecycle manager"),
    ("log_level", "info", "log level of the node (debug, info, warn, error)"),
    ("rviz", "false", "also start rviz2 with the package's RViz config"),
    ("rviz_config", None, "RViz config used when rviz is true"),
    ("tracks", "tracks", "input: the tracker's visualization_msgs/MarkerArray topic"),
    ("tracks_poses", "tracks_poses", "input: a geometry_msgs/PoseArray tracker (pose index = track id)"),
    ("map", "map", "input: nav_msgs/OccupancyGrid topic"),
    ("predicted_paths", "predicted_paths", "output: visualization_msgs/MarkerArray of the predicted paths"),
    ("predicted_points", "predicted_points", "output: sensor_msgs/PointCloud2 of the predicted points (Nav2 source)"),
    ("predicted_costmap", "predicted_costmap", "output: nav_msgs/OccupancyGrid of the graded predicted cost (Nav2 StaticLayer)"),
    ("predicted_people", "predicted_people", "output: stgnit_msgs/PredictedPeople, the typed output"),
]
TOPICS = ("tracks", "tracks_poses", "map", "predicted_paths", "predicted_points", "predicted_costmap", "predicted_people")
#: tf2's listener subscribes the absolute /tf and /tf_static; as in Nav2's bringup they are remapped to the relative
#: names, so a node in namespace robot1 reads /robot1/tf (with an empty namespace they stay /tf and /tf_static).
TF_REMAPS = [("/tf", "tf"), ("/tf_static", "tf_static")]


def generate_launch_description() -> LaunchDescription:
    share = FindPackageShare("stgnit_ros")
    files = {
        "params_file": PathJoinSubstitution([share, "config", "predictor.yaml"]),
        "rviz_config": PathJoinSubstitution([share, "rviz", "stgnit.rviz"]),
    }
    declared = [
        DeclareLaunchArgument(name, default_value=files[name] if default is None else default, description=description)
        for name, default, description in ARGUMENTS
    ]
    sim_time = {"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)}
    predictor = Node(
        package="stgnit_ros",
        executable="predictor",
        name="stgnit_predictor",
        namespace=LaunchConfiguration("namespace"),
        output="screen",
        parameters=[
            LaunchConfiguration("params_file"),
            {**sim_time, "autostart": ParameterValue(LaunchConfiguration("autostart"), value_type=bool)},
        ],
        remappings=[*TF_REMAPS, *((topic, LaunchConfiguration(topic)) for topic in TOPICS)],
        arguments=["--ros-args", "--log-level", LaunchConfiguration("log_level")],
    )
    # The RViz config names absolute topics (/tracks, ...); in the node's namespace they are remapped to
    # what the node uses, so one config serves every namespace and remapping.
    rviz = Node(
        package="rviz2",
        executable="rviz2",
        name="stgnit_rviz",
        namespace=LaunchConfiguration("namespace"),
        arguments=["-d", LaunchConfiguration("rviz_config")],
        parameters=[sim_time],
        remappings=[("/" + topic, LaunchConfiguration(topic)) for topic in TOPICS],
        condition=IfCondition(LaunchConfiguration("rviz")),
        output="screen",
    )
    return LaunchDescription([*declared, predictor, rviz])
