"""One promp_predictor node with the package's parameter file.

``ros2 launch promp_predictor node.launch.py pose_topic:=/vrpn_mocap/wrist/pose`` (node.launch.xml
is the same in launch XML). ``model_path`` and ``use_sim_time`` are given to the node after the
parameter file, so they win over the file's values.
"""

# ruff takes `launch` for this package's launch/ directory (first-party): isort's order.
from launch import LaunchDescription  # noqa: I001
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

PACKAGE = "promp_predictor"


def generate_launch_description() -> LaunchDescription:
    """The launch arguments and the node ``promp_predictor``."""
    return LaunchDescription([
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), "config",
                                                "params.yaml"]),
            description="ROS parameter file of the node"),
        DeclareLaunchArgument("pose_topic", default_value="/vrpn_mocap/wrist/pose",
                              description="wrist poses (geometry_msgs/PoseStamped)"),
        DeclareLaunchArgument("model_path", default_value="",
                              description="model file (.npz); empty: the demo model"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of the node"),
        DeclareLaunchArgument("use_sim_time", default_value="false", choices=["true", "false"],
                              description="use the /clock topic's time (bag replay)"),
        Node(
            package=PACKAGE, executable="node", name="promp_predictor",
            namespace=LaunchConfiguration("namespace"), output="screen",
            parameters=[
                LaunchConfiguration("params_file"),
                {"model_path": ParameterValue(LaunchConfiguration("model_path"), value_type=str),
                 "use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"),
                                                value_type=bool)},
            ],
            remappings=[("~/pose", LaunchConfiguration("pose_topic"))]),
    ])
