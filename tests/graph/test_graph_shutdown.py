"""Every node exits with code 0 and no traceback on SIGINT and on SIGTERM."""

import signal

import pytest

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_every_node_exits_cleanly(launch, watch, processes, signum):
    graph = launch('case1', (250.0, 100000.0), sim_params={'max_steps': 100000})
    watcher = watch(graph.formation.ids)
    graph.start_policies()
    fleet = processes.start(['ros2', 'run', 'usv_policy', 'fleet', '--ros-args', '-p',
                             'vessel_ids:=[usv9]', '-p', 'controller:=classical'])
    watcher.spin_until(lambda: watcher.step >= 20, graph)
    fleet.wait_for_line('hosting 1 policy nodes')
    every = [*graph.policies.values(), fleet, graph.manager, graph.sim]
    for process in every:
        process._signal_group(signum)
    for process in every:
        assert process.wait() == 0, process.describe()
        output = process.stdout + process.stderr
        # The EventsExecutor reports a callback that failed as '[FATAL] ...' plus 'File ...'
        # lines without the word Traceback.
        for sign in ('Traceback', 'File "', '[FATAL]'):
            assert sign not in output, process.describe()
