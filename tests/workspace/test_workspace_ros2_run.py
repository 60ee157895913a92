"""`ros2 run` in the workspace: parameters reach the node, errors are one line, no traceback."""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
SHIM = REPO_ROOT / 'tools' / 'ros2_shim.py'


def ros2_is_our_shim():
    path = shutil.which('ros2')
    return path is not None and 'USV_ROS2_SHIM' in Path(path).read_text(errors='replace')


def run(args, **kwargs):
    return subprocess.run(args, capture_output=True, text=True, timeout=120, **kwargs)


def assert_one_line_error(result, text):
    assert result.returncode != 0, result
    assert 'Traceback' not in result.stderr + result.stdout, result.stderr
    lines = result.stderr.strip().splitlines()
    assert lines and text in lines[-1], result.stderr
    return lines


@pytest.mark.ros
def test_echo_through_ros2_run_sees_parameters(processes, ros_harness):
    """The documented command, with the type learned from the publisher (no -p type)."""
    from std_msgs.msg import String

    echo = processes.start(['ros2', 'run', 'usv_tools', 'echo', '--ros-args',
                            '-p', 'topic:=/x', '-p', 'count:=1'])
    echo.wait_for_line(r"topic='/x' type='' count=1 ")
    node = ros_harness.node('x_publisher')
    publisher = node.create_publisher(String, '/x', 10)
    node.create_timer(0.1, lambda: publisher.publish(String(data='hello')))
    ros_harness.spin_until(lambda: echo.returncode is not None)
    assert echo.wait() == 0, echo.describe()
    assert [json.loads(line) for line in echo.lines['stdout']] == [{'data': 'hello'}]
    assert 'subscribed to /x [std_msgs/msg/String]' in echo.stderr


@pytest.mark.ros
def test_echo_transient_local_gets_the_latched_roster(processes, ros_harness):
    """-p qos_durability:=transient_local takes effect: a latched roster published earlier."""
    from rclpy.qos import DurabilityPolicy
    from rclpy.qos import QoSProfile
    from workspace_samples import build
    from workspace_samples import interface_class
    from workspace_samples import MESSAGES

    type_name = 'usv_formation_msgs/msg/FormationRoster'
    node = ros_harness.node('roster_publisher')
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publisher = node.create_publisher(interface_class(type_name), '/formation/roster', latched)
    publisher.publish(build(type_name))
    echo = processes.start(['ros2', 'run', 'usv_tools', 'echo', '--ros-args',
                            '-p', 'topic:=/formation/roster', '-p', f'type:={type_name}',
                            '-p', 'qos_durability:=transient_local', '-p', 'count:=1'])
    ros_harness.spin_until(lambda: echo.returncode is not None)
    assert echo.wait() == 0, echo.describe()
    assert json.loads(echo.lines['stdout'][0]) == MESSAGES[type_name]


@pytest.mark.ros
@pytest.mark.parametrize('params, text', [
    (['count:=-1'], "invalid parameter 'count' (-1): must be >= 0"),
    (['count:=abc'], "invalid parameter 'count'"),
    (['type:=no_such_pkg/msg/Nothing'], "invalid parameter 'type': unknown type"),
    (['type:=not a type'], "invalid parameter 'type'"),
    (['qos_durability:=forever'], "invalid parameter 'qos_durability'"),
    ([], "parameter 'topic' is required"),
])
def test_echo_refuses_bad_parameters(params, text):
    args = ['ros2', 'run', 'usv_tools', 'echo', '--ros-args']
    if params and not params[0].startswith('topic'):
        args += ['-p', 'topic:=/x']
    if not params:
        args = args[:-1]
    for param in params:
        args += ['-p', param]
    result = run(args)
    assert result.returncode == 2, result
    assert_one_line_error(result, text)


@pytest.mark.parametrize('args, text', [
    (['run', 'no_such_package', 'echo'], "Package 'no_such_package' not found"),
    (['run', 'usv_tools', 'no_such_executable'], 'No executable found'),
])
def test_ros2_run_unknown_package_or_executable(args, text):
    result = run(['ros2'] + args)
    assert result.returncode == 1, result
    assert assert_one_line_error(result, text) == [text]


def test_shim_refuses_other_verbs_and_prints_usage():
    if not ros2_is_our_shim():
        pytest.skip('a real ros2cli is installed; the shim is not in use')
    result = run(['ros2', 'topic', 'list'])
    assert result.returncode == 2
    assert_one_line_error(result, 'needs a full ROS 2 Jazzy install')
    assert len(result.stderr.strip().splitlines()) == 1
    result = run(['ros2', '--help'])
    assert result.returncode == 0 and 'usage: ros2 run' in result.stdout
    result = run(['ros2', 'run'])
    assert result.returncode == 2 and 'Traceback' not in result.stderr


def make_fake_prefix(tmp_path):
    """Return a prefix with package 'fake': lib/fake/tool (executable), lib/fake/data (not)."""
    prefix = tmp_path / 'prefix'
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'fake').touch()
    lib = prefix / 'lib' / 'fake'
    lib.mkdir(parents=True)
    tool = lib / 'tool'
    tool.write_text('#!/bin/sh\nfor a in "$@"; do printf "<%s>\\n" "$a"; done\n')
    tool.chmod(0o755)
    (lib / 'data').write_text('not executable\n')
    return prefix


def test_shim_resolves_like_ros2run_and_passes_arguments_through(tmp_path):
    """Run tools/ros2_shim.py itself, whatever `ros2` is on PATH."""
    prefix = make_fake_prefix(tmp_path)
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix))
    args = ['a b', '--ros-args', '-p', 'follow:=usv1', '', '*']
    result = run([sys.executable, str(SHIM), 'run', 'fake', 'tool'] + args, env=env)
    assert result.returncode == 0, result
    assert result.stdout.splitlines() == [f'<{a}>' for a in args]
    result = run([sys.executable, str(SHIM), 'run', 'fake', 'data'], env=env)
    assert result.returncode == 1 and result.stderr.strip() == 'No executable found'
    result = run([sys.executable, str(SHIM), 'run', '--prefix', 'env X=1', 'fake', 'tool', 'y'],
                 env=env)
    assert result.returncode == 0 and result.stdout.splitlines() == ['<y>'], result
