"""Every usv_formation_msgs message and service crosses a process boundary."""

import json
from pathlib import Path
import sys

import pytest
from workspace_samples import build
from workspace_samples import fill
from workspace_samples import interface_class
from workspace_samples import MESSAGES
from workspace_samples import SERVICES

HERE = Path(__file__).resolve().parent

pytestmark = pytest.mark.ros


def short_name(type_name):
    return type_name.rsplit('/', 1)[1]


def test_every_message_type_reaches_an_echo_process(processes, ros_harness):
    """The test publishes one sample of each type; `ros2 run usv_tools echo` prints it."""
    echoes = {}
    for type_name in MESSAGES:
        topic = f'/test/{short_name(type_name)}'
        echoes[type_name] = processes.start([
            'ros2', 'run', 'usv_tools', 'echo', '--ros-args', '-p', f'topic:={topic}',
            '-p', f'type:={type_name}', '-p', 'count:=1'])
    node = ros_harness.node('sample_publisher')
    publishers = {
        type_name: node.create_publisher(interface_class(type_name),
                                         f'/test/{short_name(type_name)}', 10)
        for type_name in MESSAGES}
    samples = {type_name: build(type_name) for type_name in MESSAGES}

    def publish_until_all_printed():
        pending = [t for t, p in echoes.items() if not p.lines['stdout']]
        for type_name in pending:
            assert echoes[type_name].returncode is None, echoes[type_name].describe()
            publishers[type_name].publish(samples[type_name])
        return not pending

    node.create_timer(0.1, publish_until_all_printed)
    ros_harness.spin_until(lambda: all(p.lines['stdout'] for p in echoes.values()))

    for type_name, process in echoes.items():
        assert process.wait() == 0, process.describe()
        assert len(process.lines['stdout']) == 1, process.describe()
        received = json.loads(process.lines['stdout'][0])
        assert received == MESSAGES[type_name], type_name


def test_every_service_type_crosses_processes(processes, ros_harness):
    """A server process answers each service; the test is the client in its own process."""
    server = processes.start([sys.executable, str(HERE / 'service_server.py')])
    server.wait_for_line('^ready$', stream='stdout')
    node = ros_harness.node('sample_client')
    for type_name, (request_values, response_values) in SERVICES.items():
        srv_type = interface_class(type_name)
        client = node.create_client(srv_type, f'/test/{short_name(type_name)}')
        ros_harness.spin_until(lambda: client.service_is_ready())
        request = fill(srv_type.Request(), request_values)
        future = client.call_async(request)
        ros_harness.spin_until(future.done)
        response = future.result()
        from usv_tools.message_json import message_to_dict
        assert message_to_dict(response) == response_values, type_name
        line = server.wait_for_line(f'"service": "{type_name}"', stream='stdout')
        assert json.loads(line)['request'] == request_values, type_name
    assert server.returncode is None, server.describe()


def test_constants():
    """The role constants documented in FormationAssignment and JoinFormation."""
    assignment = interface_class('usv_formation_msgs/msg/FormationAssignment')
    join = interface_class('usv_formation_msgs/srv/JoinFormation').Request
    assert (assignment.ROLE_LEADER, assignment.ROLE_LEFT, assignment.ROLE_RIGHT) == (0, 1, 2)
    assert (join.ROLE_LEADER, join.ROLE_LEFT, join.ROLE_RIGHT, join.ROLE_ANY) == (0, 1, 2, 255)
