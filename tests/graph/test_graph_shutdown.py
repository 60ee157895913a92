"""Every node exits with code 0, no traceback and all its output on SIGINT and SIGTERM."""

import json
import os
import signal
import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_every_node_exits_cleanly(launch, watch, processes, signum, tmp_path):
    # Every kind: simulator, manager, leader and follower processes, a fleet host whose node
    # waits to join, a recorder; each gets the signal while the graph runs and publishes.
    graph = launch('case1', (250.0, 100000.0), sim_params={'max_steps': 100000})
    watcher = watch(graph.formation.ids)
    recorder = processes.start(['ros2', 'run', 'usv_tools', 'recorder', '--ros-args', '-p',
                                f'output:={tmp_path / "bag"}', '-p', 'all:=true'])
    recorder.wait_for_line(r'recording all topics')
    graph.start_policies()
    fleet = processes.start(['ros2', 'run', 'usv_policy', 'fleet', '--ros-args', '-p',
                             'vessel_ids:=[usv9]', '-p', 'controller:=classical'])
    watcher.spin_until(lambda: watcher.step >= 20, graph)
    fleet.wait_for_line('hosting 1 policy nodes')
    recorder.wait_for_line(r'/clock: first message recorded')
    every = [*graph.policies.values(), fleet, graph.manager, graph.sim, recorder]
    for process in every:
        process._signal_group(signum)
    for process in every:
        # 0, not -9: nobody (the harness's safety net included) had to SIGKILL it.
        assert process.wait() == 0, process.describe()
        output = process.stdout + process.stderr
        # The EventsExecutor reports a callback that failed as '[FATAL] ...' plus 'File ...'
        # lines without the word Traceback.
        for sign in ('Traceback', 'File "', '[FATAL]'):
            assert sign not in output, process.describe()
    assert 'closed bag' in recorder.stderr, recorder.describe()


ENDING = """
from rclpy.node import Node
from rclpy.task import Future
from usv_graph.node_runner import declare_executor
from usv_graph.node_runner import run_node
from usv_graph.parameters import ValidatedParameters


class Ending(Node):
    def __init__(self):
        super().__init__('ending')
        declare_executor(ValidatedParameters(self).declare)
        self.finished = Future()
        self.create_timer(0.05, self.finish)

    def finish(self):
        self.get_logger().info('finishing with code 3')
        print('last line on stdout', end='')
        self.finished.set_result(3)

    def destroy_node(self):
        print(' after the spin')
        return super().destroy_node()


run_node(Ending)
print('never printed: run_node ends the process')
"""


@pytest.mark.ros
def test_run_node_ends_the_process_with_its_code_and_all_its_output():
    # Output to pipes and no PYTHONUNBUFFERED: both streams are block-buffered.
    env = {key: value for key, value in os.environ.items()
           if key not in ('PYTHONUNBUFFERED', 'RCUTILS_LOGGING_BUFFERED_STREAM')}
    result = subprocess.run([sys.executable, '-c', ENDING], capture_output=True, text=True,
                            env=env, timeout=60)
    assert result.returncode == 3, result
    assert result.stdout == 'last line on stdout after the spin\n', result
    assert 'finishing with code 3' in result.stderr, result
    assert 'Traceback' not in result.stderr, result


PINNING = """
import json, os, threading
from usv_graph.node_runner import pin_threads_to_one_cpu
allowed = sorted(os.sched_getaffinity(0))
stop = threading.Event()
threads = [threading.Thread(target=stop.wait) for _ in range(3)]
for thread in threads:
    thread.start()
pin_threads_to_one_cpu()
pinned = {tid: sorted(os.sched_getaffinity(int(tid))) for tid in os.listdir('/proc/self/task')}
stop.set()
print(json.dumps({'allowed': allowed, 'pinned': pinned}))
"""


@pytest.mark.skipif(not hasattr(os, 'sched_setaffinity'), reason='Linux only')
def test_the_teardown_puts_every_thread_of_the_process_on_one_cpu():
    # Every thread: Fast DDS's receive threads as well as the one that destroys the node.
    result = json.loads(subprocess.run([sys.executable, '-c', PINNING], capture_output=True,
                                       text=True, check=True).stdout)
    assert len(result['pinned']) >= 4
    assert all(cpus == [result['allowed'][0]] for cpus in result['pinned'].values())
