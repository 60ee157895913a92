"""The recorder stores every message it was sent, closes the bag on SIGINT and SIGTERM."""

from collections import Counter
from pathlib import Path
import signal
import sys

import pytest
from ruamel.yaml import YAML

HERE = Path(__file__).resolve().parent
VESSELS, COUNT = 3, 400


def read_bag(path):
    """Return ({topic: [message, ...]}, AnyReader topics) of the bag at path."""
    from rosbags.highlevel import AnyReader

    messages = {}
    with AnyReader([Path(path)]) as reader:
        topics = {name: info.msgcount for name, info in reader.topics.items()}
        for connection, _, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype))
    return messages, topics


def metadata(path):
    with open(Path(path) / 'metadata.yaml', encoding='utf-8') as stream:
        return YAML(typ='safe').load(stream)['rosbag2_bagfile_information']


def start_recorder(processes, bag, storage, *params):
    recorder = processes.start(['ros2', 'run', 'usv_tools', 'recorder', '--ros-args',
                                '-p', f'output:={bag}', '-p', f'storage:={storage}', *params])
    recorder.wait_for_line(r'recording .* into')
    return recorder


@pytest.mark.ros
# Each storage and each stop signal once: the flush on stop does not depend on which signal.
@pytest.mark.parametrize('storage,signum', [('mcap', signal.SIGINT), ('sqlite3', signal.SIGTERM)])
def test_recorder_keeps_every_message(processes, tmp_path, storage, signum):
    bag = tmp_path / 'bag'
    recorder = start_recorder(processes, bag, storage, '-p', 'all:=true',
                              '-p', 'split_duration:=0.5')
    publisher = processes.start([sys.executable, HERE / 'burst_publisher.py', VESSELS, COUNT,
                                 0.002])
    publisher.wait_for_line(r'^published \d+ messages', timeout=120)
    # Signal at once: whatever DDS delivered but the recorder has not written yet must be
    # drained, not dropped.
    recorder.popen.send_signal(signum)
    assert recorder.wait() == 0, recorder.describe()
    assert 'Traceback' not in recorder.stderr

    messages, topics = read_bag(bag)
    for i in range(VESSELS):
        for kind in ('state', 'cmd'):
            topic = f'/usv{i}/{kind}'
            assert topics[topic] == COUNT, topic
            assert [m.step for m in messages[topic]] == list(range(COUNT)), topic
    assert sum(m.safe_fallback for m in messages['/usv0/cmd']) == len(range(0, COUNT, 7))
    assert [m.revision for m in messages['/formation/roster']] == [1]

    info = metadata(bag)
    assert info['version'] == 9
    assert info['storage_identifier'] == storage
    assert len(info['relative_file_paths']) >= 2  # split_duration took effect
    assert all((bag / name).is_file() for name in info['relative_file_paths'])
    assert [p for p in bag.iterdir() if p.is_dir()] == []
    by_topic = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    state = by_topic['/usv1/state']
    assert state['message_count'] == COUNT
    assert state['topic_metadata']['type'] == 'usv_formation_msgs/msg/VesselState'
    assert state['topic_metadata']['type_description_hash'].startswith('RIHS01_')
    (qos,) = state['topic_metadata']['offered_qos_profiles']
    assert (qos['reliability'], qos['durability']) == ('reliable', 'volatile')
    (qos,) = by_topic['/formation/roster']['topic_metadata']['offered_qos_profiles']
    assert (qos['reliability'], qos['durability']) == ('reliable', 'transient_local')
    assert qos['deadline'] == {'sec': 9223372036, 'nsec': 854775807}  # infinite, as rosbag2


@pytest.mark.ros
def test_recorder_explicit_topics_only(processes, tmp_path):
    bag = tmp_path / 'bag'
    recorder = start_recorder(processes, bag, 'mcap',
                              '-p', 'topics:=[/usv1/state, /formation/roster]')
    publisher = processes.start([sys.executable, HERE / 'burst_publisher.py', 2, 50, 0.0,
                                 '/usv1/state,/formation/roster'])
    publisher.wait_for_line(r'^published', timeout=120)
    recorder.popen.send_signal(signal.SIGINT)
    assert recorder.wait() == 0, recorder.describe()
    _, topics = read_bag(bag)
    assert topics == {'/usv1/state': 50, '/formation/roster': 1}


@pytest.mark.ros
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_recorder_sigkill_keeps_the_closed_files(processes, tmp_path, storage):
    """After a SIGKILL, metadata.yaml names the closed split files: a readable bag."""
    bag = tmp_path / 'bag'
    recorder = start_recorder(processes, bag, storage, '-p', 'all:=true',
                              '-p', 'split_duration:=0.5')
    publisher = processes.start([sys.executable, HERE / 'burst_publisher.py', 1, 1500, 0.002])
    publisher.wait_for_line('halfway', timeout=120)
    recorder.popen.send_signal(signal.SIGKILL)
    recorder.wait()

    messages, topics = read_bag(bag)
    steps = [m.step for m in messages.get('/usv0/state', [])]
    assert 0 < len(steps) < 1500
    assert steps == list(range(len(steps)))
    assert topics['/usv0/state'] == len(steps)
    assert len([p for p in bag.iterdir() if p.is_dir()]) <= 1  # the file that was open


@pytest.mark.ros
def test_recorder_logs_each_change_of_its_matched_publishers(processes, tmp_path):
    """The lines that tell a mission runner what the bag gets: matched, recorded, gone."""
    from usv_tools.recorder import matched_publishers
    from usv_tools.recorder import topics_with_messages

    recorder = start_recorder(processes, tmp_path / 'bag', 'mcap', '-p', 'all:=true')
    publisher = processes.start([sys.executable, HERE / 'burst_publisher.py', 1, 5])
    recorder.wait_for_line(r'\]: /usv0/cmd: 1 matched publisher\(s\)$')
    publisher.wait_for_line('published')
    assert matched_publishers(recorder.stderr)['/usv0/state'] == 1, recorder.describe()
    recorder.wait_for_line(r'\]: /usv0/cmd: first message recorded$')
    assert {'/usv0/state', '/usv0/cmd'} <= topics_with_messages(recorder.stderr)
    assert recorder.stderr.count('/usv0/state: first message recorded') == 1  # of 5
    publisher.popen.send_signal(signal.SIGINT)
    publisher.wait()  # its exit code is not the subject (a CI run once saw 1 after SIGINT)
    recorder.wait_for_line(r'\]: /usv0/cmd: 0 matched publisher\(s\)$')
    recorder.wait_for_line(r'\]: /usv0/state: 0 matched publisher\(s\)$')
    counts = matched_publishers(recorder.stderr)
    assert (counts['/usv0/state'], counts['/usv0/cmd']) == (0, 0), recorder.describe()


@pytest.mark.ros
def test_recorder_keeps_every_message_of_a_graph_run(processes, ros_harness, ros_domain,
                                                     tmp_path):
    """An independent reliable subscriber's messages of a whole lockstep run are all recorded.

    With the mission's default storage (mcap); test_recorder_keeps_every_message covers both.
    """
    from rclpy.qos import HistoryPolicy
    from rclpy.qos import QoSProfile
    from rclpy.qos import ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from usv_formation_msgs.msg import VesselCommand
    from usv_formation_msgs.msg import VesselState

    ids = ['usv0', 'usv1', 'usv2']  # case1
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    node = ros_harness.node('independent_counter')
    received = {}
    for vessel_id in ids:
        for kind, msg_type in (('state', VesselState), ('cmd', VesselCommand)):
            topic = f'/{vessel_id}/{kind}'
            node.create_subscription(msg_type, topic,
                                     lambda raw, t=topic: received.setdefault(t, []).append(raw),
                                     qos, raw=True)
    runner = processes.start(['ros2', 'run', 'usv_tools', 'mission', '--formation',
                              'params/formations/case1.yaml', '--goal', '50,450',
                              '--controller', 'classical',
                              '--output', tmp_path / 'run', '--domain-id', ros_domain])
    ros_harness.spin_until(lambda: runner.returncode is not None, timeout=170)
    assert runner.wait() == 0, runner.describe()

    from rosbags.highlevel import AnyReader
    recorded, steps, step_of = {}, {}, {}
    with AnyReader([tmp_path / 'run' / 'bag']) as reader:
        for connection, _, raw in reader.messages():
            recorded.setdefault(connection.topic, Counter())[bytes(raw)] += 1
            if connection.msgtype.startswith('usv_formation_msgs/msg/Vessel'):
                step_of[bytes(raw)] = reader.deserialize(raw, connection.msgtype).step
                steps.setdefault(connection.topic, set()).add(step_of[bytes(raw)])
    last = max(steps['/usv0/state'])
    assert last > 10
    assert set(received) <= set(steps)
    logs = tmp_path / 'run' / 'logs'
    for topic, messages in received.items():
        missing = Counter(bytes(m) for m in messages) - recorded[topic]
        # The held simulator republishes step 0 until it is started; copies sent before the
        # recorder's subscription matched reach only the earlier in-test subscriber.
        msg_type = VesselState if topic.endswith('/state') else VesselCommand
        lost = [deserialize_message(raw, msg_type) for raw in missing
                if raw not in recorded[topic]]
        vessel_id = topic.split('/')[1]
        assert not lost, (f'{topic}: not in the bag: {lost}; recorded steps '
                          f'{sorted(steps[topic])}\n{runner.describe()}\n--- recorder ---\n'
                          f'{(logs / "recorder.log").read_text()}\n--- {vessel_id} ---\n'
                          f'{(logs / f"{vessel_id}.log").read_text()}')
        assert {step_of[raw] for raw in missing} <= {0}, f'{topic}: lost after step 0'
    for vessel_id in ids:
        assert steps[f'/{vessel_id}/state'] == set(range(last + 1))
        assert set(range(last)) <= steps[f'/{vessel_id}/cmd']
