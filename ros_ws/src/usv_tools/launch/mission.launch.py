"""
Launch a mission's nodes with ROS 2 launch (needs a full ROS 2 Jazzy install: launch_ros).

::

    ros2 launch usv_tools mission.launch.py formation:=params/formations/case3.yaml \
        goal:=450,450 mode:=lockstep controller:=ddpg models:=models bag:=output/run1/bag

The nodes and parameters are usv_tools.mission_graph's, the table ``ros2 run usv_tools
mission`` starts from, so both start the same graph. Unlike the runner, launch starts every
node at once (it does not wait for the recorder before the policies start), does not stop at
the end of the run and does not run the analyzer: stop it with Ctrl-C, then run
``ros2 run usv_tools analyze <bag>``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.actions import OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from usv_tools.mission_graph import mission_nodes
from usv_tools.mission_graph import MissionConfig

ARGUMENTS = {
    'formation': ('params/formations/case3.yaml', 'formation YAML'),
    'goal': ('450,450', 'leader goal X,Y in m'),
    'mode': ('lockstep', 'lockstep or realtime'),
    'rate_factor': ('1.0', 'realtime samples per wall second'),
    'controller': ('ddpg', 'ddpg or classical'),
    'models': ('models', 'directory of the TorchScript actors'),
    'vessels': ('params/vessels.yaml', 'vessel limits YAML'),
    'bag': ('output/launch/bag', 'bag directory the recorder creates'),
    'storage': ('mcap', 'mcap or sqlite3'),
    'max_steps': ('300', 'step limit of the run'),
    'lockstep_timeout': ('1.0', 'lockstep: wall seconds to wait for the commands of a step'),
    'fleet': ('false', 'true: one fleet host process for every policy node'),
}


def _nodes(context):
    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    config = MissionConfig(
        formation=value['formation'], goal=tuple(float(v) for v in value['goal'].split(',')),
        mode=value['mode'], rate_factor=float(value['rate_factor']),
        controller=value['controller'], models=value['models'], vessels=value['vessels'],
        bag=value['bag'], storage=value['storage'], max_steps=int(value['max_steps']),
        lockstep_timeout=float(value['lockstep_timeout']), fleet=value['fleet'].lower() == 'true')
    return [Node(package=spec.package, executable=spec.executable, name=None,
                 namespace=spec.namespace or None, parameters=[spec.parameters],
                 output='screen')
            for spec in mission_nodes(config)]


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=description)
         for name, (default, description) in ARGUMENTS.items()]
        + [OpaqueFunction(function=_nodes)])
