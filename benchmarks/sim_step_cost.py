"""CPU time of one lockstep simulator step against the vessel count, old code and new.

::

    source activate.sh
    git -C /work/main worktree add --detach /work/wt/simstep-old main   # the old code, once
    python benchmarks/sim_step_cost.py --old /work/wt/simstep-old      # output/sim_step_cost.json
    python benchmarks/sim_step_cost.py --sizes 48 --repeats 1 --profile /tmp/sim.prof

Each run starts the real simulator node as its own process (``usv_sim.simulator:main``, what
``ros2 run usv_sim simulator`` runs, on its default executor) with a binary-tree formation in
lockstep, and no policy nodes: this benchmark's feeder node answers every ``/<id>/state`` it
receives with a command for that step on ``/<id>/cmd``, so the simulator goes through its
whole step path: waking up for and taking each command, checking it, the last one's
``_advance`` (eq. (1) for every vessel), the state, clock and status messages, their
publication to a reader in another process, its timers and its DDS threads. The figure is the
simulator process's CPU time (user + system, all threads, from /proc) per step between step
20 and the last step, and that of its main (executor) thread alone; the feeder's CPU is not
counted. The steps per second are those of this feeder-driven pair and only indicative.

The old code is another checkout (``--old``, e.g. a worktree of main): its simulator runs
with that checkout's ``ros_ws/src`` packages in front of ``PYTHONPATH``, so it imports that
usv_sim, usv_graph and usv_formation; the messages come from this checkout's install (their
definitions are the same). Old and new runs alternate per size and repetition; the median of
the repetitions is reported with the ratio old / new. ``--profile FILE`` runs the (new)
simulator under cProfile, in CPU time, and writes its statistics to FILE.
"""

import argparse
import json
import os
from pathlib import Path
import statistics
import sys
import threading
import time

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'benchmarks'))

from bench_graph import cpu_seconds  # noqa: E402
from bench_graph import lease_ros_domain  # noqa: E402
from bench_graph import reference_cpu_ms  # noqa: E402
from bench_graph import Run  # noqa: E402
from bench_graph import tree_formation  # noqa: E402
from bench_graph import write_result  # noqa: E402

FIRST_STEP = 20
_SIMULATOR = 'from usv_sim.simulator import main\nmain()\n'
# run_node ends the process at once (os._exit); the profile is of its spin_nodes.
_PROFILED_SIMULATOR = (
    'import cProfile, os, time\nfrom usv_graph.node_runner import spin_nodes\n'
    'from usv_sim.simulator import SimulatorNode\n'
    'profiler = cProfile.Profile(time.thread_time)\n'
    'profiler.runcall(spin_nodes, SimulatorNode)\n'
    "profiler.dump_stats(os.environ['SIM_STEP_PROFILE'])\n")


def source_path(checkout):
    """Return the ``ros_ws/src/<package>`` directories of ``checkout``, ':'-joined."""
    src = Path(checkout).resolve() / 'ros_ws' / 'src'
    return ':'.join(str(p) for p in sorted(src.iterdir()) if (p / p.name).is_dir())


class Feeder:
    """Answers each vessel's state of step k with a command for step k, as a policy node.

    It works on the serialized messages (a raw subscription, the step read from and written
    into the CDR bytes at the offset the vessel's id gives) so that it costs little and keeps
    up with the simulator. A republished state is answered again (the simulator drops the
    repeat): the first answer is lost when the simulator's command reader had not matched the
    feeder's writer yet.
    """

    def __init__(self, node, ids):
        from rclpy.serialization import serialize_message
        from usv_formation_msgs.msg import VesselCommand
        from usv_formation_msgs.msg import VesselState
        from usv_graph.qos import COMMAND_PUBLISHER_QOS
        from usv_graph.qos import STATE_QOS
        from usv_graph.topics import command_topic
        from usv_graph.topics import state_topic

        self.answered = dict.fromkeys(ids, -1)
        self.vessels = {}
        for i, vessel_id in enumerate(ids):
            command = VesselCommand(id=vessel_id, acceleration=0.01 * (i % 3 - 1),
                                    turn_rate=0.001 * (i % 5 - 2))
            command.header.frame_id = 'map'
            data = serialize_message(command)
            # Both types begin with the header (stamp, frame_id 'map') and the id, then the
            # step: 4 bytes of encapsulation, 16 of header, the id string padded to 4.
            offset = 4 + 16 + 4 + (len(vessel_id.encode()) + 1 + 3) // 4 * 4
            self.vessels[vessel_id] = (
                node.create_publisher(VesselCommand, command_topic(vessel_id),
                                      COMMAND_PUBLISHER_QOS), data, offset)
            node.create_subscription(VesselState, state_topic(vessel_id),
                                     lambda data, v=vessel_id: self._on_state(v, data),
                                     STATE_QOS, raw=True)

    def _on_state(self, vessel_id, data):
        publisher, command, offset = self.vessels[vessel_id]
        step = int.from_bytes(data[offset:offset + 4], 'little')
        if step < self.answered[vessel_id]:
            return
        self.answered[vessel_id] = step
        publisher.publish(command[:offset] + data[offset:offset + 4] + command[offset + 4:])


def thread_cpu_seconds(pid):
    """CPU seconds so far of a process's threads: ``{'main': s, 'python': s, 'dds.*': s}``.

    ``main`` is the main (executor) thread, ``python`` the process's other Python threads
    (the command readers' wakers), the others Fast DDS's threads by name.
    """
    seconds = {}
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{tid}/stat', encoding='ascii') as stream:
                head, _, tail = stream.read().rpartition(')')
        except OSError:  # the thread ended
            continue
        fields = tail.split()
        name = 'main' if int(tid) == pid else head.partition('(')[2]
        name = name.rstrip('0123456789.').replace('.shm', '.shm.*').replace('.ev', '.ev.*')
        seconds[name] = seconds.get(name, 0.0) + (
            int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    return seconds


def wait_for(predicate, timeout, sim):
    """Poll ``predicate`` (the executor spins in its own thread) until true or timeout."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline or sim.poll() is not None:
            raise RuntimeError(f'the simulator run did not get there; see {sim.log}')
        time.sleep(0.01)


class Probe:
    """The feeder and the newest /sim/status in one node, spun by its own thread."""

    def __init__(self, ids):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from usv_formation_msgs.msg import SimStatus
        from usv_graph.qos import LATCHED_QOS
        from usv_graph.topics import SIM_STATUS_TOPIC

        self.status = None
        self.node = rclpy.create_node('sim_step_feeder')
        Feeder(self.node, ids)
        self.node.create_subscription(SimStatus, SIM_STATUS_TOPIC, self._on_status,
                                      LATCHED_QOS)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def _on_status(self, msg):
        self.status = msg

    def close(self):
        self.executor.shutdown()
        self._thread.join()
        self.node.destroy_node()


def measure(checkout, size, steps, profile=None):
    """Run the simulator of ``checkout`` with ``size`` vessels; return its figures."""
    formation = tree_formation(size, ROOT / 'output' / 'bench_formations' / f'tree{size}.yaml')
    probe = Probe([f'usv{i}' for i in range(size)])
    env = dict(os.environ)
    env['PYTHONPATH'] = source_path(checkout) + (
        ':' + env['PYTHONPATH'] if env.get('PYTHONPATH') else '')
    if profile:
        env['SIM_STEP_PROFILE'] = str(Path(profile).resolve())
    run = Run(ROOT / 'output' / 'bench_logs')
    try:
        sim = run.start_command('simulator', [
            sys.executable, '-c', _PROFILED_SIMULATOR if profile else _SIMULATOR,
            '--ros-args', '-p', f'formation:={formation}', '-p', 'goal:=[250.0,1000000.0]',
            '-p', 'mode:=lockstep', '-p', f'max_steps:={FIRST_STEP + steps}',
            '--log-level', 'warn'], env=env)
        wait_for(lambda: probe.status is not None and probe.status.step >= FIRST_STEP,
                 120.0, sim)
        first, start_wall = probe.status.step, time.monotonic()
        start = cpu_seconds(sim.pid), thread_cpu_seconds(sim.pid)
        wait_for(lambda: probe.status.done, 600.0, sim)
        wall = time.monotonic() - start_wall
        end = cpu_seconds(sim.pid), thread_cpu_seconds(sim.pid)
        status = probe.status
    finally:
        run.stop()
        probe.close()
    count = status.step - first
    if count < steps // 2 or any(c.missing for c in status.vessels):
        raise RuntimeError(f'{checkout}: {count} steps measured, missing '
                           f'{[c.missing for c in status.vessels]}; see {sim.log}')
    return {'ms_per_step': round(1e3 * (end[0] - start[0]) / count, 3),
            'threads_ms_per_step': {
                name: round(1e3 * (seconds - start[1].get(name, 0.0)) / count, 3)
                for name, seconds in sorted(end[1].items())},
            'steps_per_s': round(count / wall, 1)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--old', help='checkout of the old code (e.g. a worktree of main)')
    parser.add_argument('--sizes', default='6,24,48,100')
    parser.add_argument('--steps', type=int, default=400, help='measured steps per run')
    parser.add_argument('--repeats', type=int, default=3, help='runs per code and size')
    parser.add_argument('--profile', help='profile the new simulator (cProfile) into this file')
    parser.add_argument('--out', default=str(ROOT / 'output' / 'sim_step_cost.json'))
    args = parser.parse_args()
    lease_ros_domain('sim_step_cost')
    codes = {'new': ROOT}
    if args.old:
        codes['old'] = Path(args.old)
    result = {'machine': {'cpus': os.cpu_count(), 'load_average_start': os.getloadavg(),
                          'reference_cpu_ms': reference_cpu_ms()},
              'codes': {name: str(path.resolve()) for name, path in codes.items()},
              'steps': args.steps, 'sizes': []}
    import rclpy

    rclpy.init()
    try:
        for size in (int(s) for s in args.sizes.split(',') if s):
            runs = {name: [] for name in codes}
            for _ in range(args.repeats):
                for name, checkout in sorted(codes.items()):
                    profile = args.profile if name == 'new' else None
                    runs[name].append(measure(checkout, size, args.steps, profile))
            entry = {'vessels': size}
            for name, results in runs.items():
                entry[name] = {key: statistics.median(r[key] for r in results)
                               for key in ('ms_per_step', 'steps_per_s')}
                entry[name]['threads_ms_per_step'] = {
                    thread: statistics.median(r['threads_ms_per_step'].get(thread, 0.0)
                                              for r in results)
                    for thread in results[0]['threads_ms_per_step']}
                entry[name]['ms_per_step_runs'] = [r['ms_per_step'] for r in results]
            if 'old' in entry:
                entry['ratio_old_to_new'] = round(
                    entry['old']['ms_per_step'] / entry['new']['ms_per_step'], 2)
            result['sizes'].append(entry)
            print(json.dumps(entry), flush=True)
    finally:
        rclpy.shutdown()
    write_result(result, args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
