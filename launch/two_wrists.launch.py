"""Two promp_predictor nodes, one per wrist: ``/left/promp_predictor`` and
``/right/promp_predictor``, each with its own pose topic and model, both with the parameter file.

``ros2 launch promp_predictor two_wrists.launch.py left_pose_topic:=/vrpn_mocap/left_wrist/pose
right_model:=/path/right.npz`` (two_wrists.launch.xml is the same in launch XML).
"""

# ruff takes `launch` for this package's launch/ directory (first-party): isort's order.
from launch import LaunchDescription  # noqa: I001
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

PACKAGE = "promp_predictor"
SIDES = ("left", "right")


def wrist_arguments(side: str) -> list[DeclareLaunchArgument]:
    """``<side>_pose_topic`` and ``<side>_model``."""
    return [
        DeclareLaunchArgument(f"{side}_pose_topic", default_value=f"/vrpn_mocap/{side}_wrist/pose",
                              description=f"{side} wrist poses (geometry_msgs/PoseStamped)"),
        DeclareLaunchArgument(f"{side}_model", default_value="",
                              description=f"model file (.npz) of the {side} wrist; empty: the "
                                          "demo model"),
    ]


def wrist_node(side: str) -> Node:
    """The node of one wrist, in the namespace ``side``."""
    return Node(
        package=PACKAGE, executable="node", name="promp_predictor", namespace=side,
        output="screen",
        parameters=[
            LaunchConfiguration("params_file"),
            {"model_path": ParameterValue(LaunchConfiguration(f"{side}_model"), value_type=str),
             "use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"),
                                            value_type=bool)},
        ],
        remappings=[("~/pose", LaunchConfiguration(f"{side}_pose_topic"))])


def generate_launch_description() -> LaunchDescription:
    """The launch arguments and the two nodes."""
    return LaunchDescription([
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), "config",
                                                "params.yaml"]),
            description="ROS parameter file of both nodes"),
        *(argument for side in SIDES for argument in wrist_arguments(side)),
        DeclareLaunchArgument("use_sim_time", default_value="false", choices=["true", "false"],
                              description="use the /clock topic's time (bag replay)"),
        *(wrist_node(side) for side in SIDES),
    ])
