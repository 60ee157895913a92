"""
Launch a mission's nodes with ROS 2 launch (needs a full ROS 2 Jazzy install: launch_ros).

::

    ros2 launch usv_tools mission.launch.py formation:=params/formations/case3.yaml \
        goal:=450,450 mode:=lockstep controller:=ddpg models:=models bag:=output/run1/bag

A thin wrapper of usv_tools.mission_graph: its arguments are ``LAUNCH_ARGUMENTS``, its nodes
``mission_nodes(launch_config(arguments))``, the table ``ros2 run usv_tools mission`` starts
from. Unlike the runner, launch starts every node at once (it does not wait for the recorder
before the policies start, nor hold the simulator until the recorder has every writer), does
not stop at the end of the run and does not run the analyzer: stop it with Ctrl-C, then run
``ros2 run usv_tools analyze <bag>``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.actions import OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from usv_tools.mission_graph import LAUNCH_ARGUMENTS
from usv_tools.mission_graph import launch_config
from usv_tools.mission_graph import mission_nodes


def _nodes(context):
    config = launch_config({name: LaunchConfiguration(name).perform(context)
                            for name in LAUNCH_ARGUMENTS})
    return [Node(package=spec.package, executable=spec.executable, name=None,
                 namespace=spec.namespace or None, parameters=[spec.parameters],
                 ros_arguments=list(spec.ros_arguments), output='screen')
            for spec in mission_nodes(config)]


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=description)
         for name, (default, description) in LAUNCH_ARGUMENTS.items()]
        + [OpaqueFunction(function=_nodes)])
