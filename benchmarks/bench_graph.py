"""Benchmark of the ROS 2 node graph (a script, not a test); writes output/bench_graph.json.

::

    source activate.sh
    python benchmarks/bench_graph.py                       # full: 600 s of realtime
    python benchmarks/bench_graph.py --duration 60 --steps 300    # quick

1. Lockstep sim steps per second for 3, 6, 12 and 24 vessels (binary-tree formations: vessel
   i follows vessel (i - 1) // 2, left for odd i), classical controller, with one process per
   vessel and with the fleet host; the rate is taken between sample 10 and the last sample
   from the simulator's /sim/status, so start-up is excluded.
2. Realtime mode at rate_factor 1.0 with case3 for --duration seconds: the simulator's
   state-publication -> command-arrival latency (p50, p99, max) and the missing commands.
3. Resident memory (VmRSS) of every per-vessel process.
4. CPU time per sample of the simulator, the manager, the policy processes and this
   benchmark's own monitor node (every run).
5. With ``--check-trajectory``: the largest distance (m) between a vessel's last state and the
   offline evaluator's state of the same step (``trajectory_max_error_m``; classical only).
6. The state of the machine around every run: the CPU time of a fixed reference workload just
   before it (``reference_cpu_ms``; the same work, so a higher figure means a slower machine)
   and the share of the run's CPU time the hypervisor stole (``steal_share``). On this shared
   2-core VM the same graph has run 3 times slower in some hours than in others, its CPU time
   per sample 3 times higher, so a rate means little without them.
"""

import argparse
import json
import math
import os
from pathlib import Path
import platform
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import yaml

ROOT = Path(__file__).resolve().parent.parent
# Out of reach: every run ends at its step limit.
GOAL = (250.0, 100000.0)
LOGS = ROOT / 'output' / 'bench_logs'
_LEASES = []


def tree_formation(count, path):
    """Write a ``count``-vessel binary-tree formation file and return its path."""
    vessels = [{'id': 'usv0', 'type': 'leader', 'position': [250.0, 250.0]}]
    for i in range(1, count):
        parent = (i - 1) // 2
        depth = (i + 1).bit_length() - 1
        vessels.append({'id': f'usv{i}', 'type': 'left' if i % 2 else 'right',
                        'follow': f'usv{parent}', 'distance': 30.0, 'angle_deg': 150.0,
                        'position': [250.0 + (i % 2 * 2 - 1) * 30.0 * depth,
                                     250.0 - 30.0 * depth - 5.0 * i]})
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({'name': f'tree{count}', 'vessels': vessels}))
    return path


class Run:
    """Processes of one graph run, all stopped with SIGINT at the end.

    ``env``: the environment of every process it starts (default: this one's).
    """

    def __init__(self, logs=LOGS, env=None):
        self.processes = []
        self.logs = logs
        self.env = env
        logs.mkdir(parents=True, exist_ok=True)

    def start(self, *args):
        """Start ``ros2 run *args``, logging to LOGS/NN_<executable>.log."""
        return self.start_command(args[1], ['ros2', 'run', *args])

    def start_command(self, name, command, env=None):
        """Start ``command`` (a list) with ``env``, logging to LOGS/NN_<name>.log."""
        log = self.logs / f'{len(self.processes):02d}_{name}.log'
        with open(log, 'w', encoding='utf-8') as stream:
            process = subprocess.Popen(command, cwd=ROOT, env=env or self.env,
                                       stdin=subprocess.DEVNULL,
                                       stdout=stream, stderr=stream, start_new_session=True)
        process.log = log
        self.processes.append(process)
        return process

    def stop(self):
        for process in reversed(self.processes):
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGINT)
        for process in self.processes:
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)


def rss_mb(pid):
    """Resident memory of a process in MB."""
    with open(f'/proc/{pid}/status', encoding='ascii') as stream:
        for line in stream:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    return float('nan')


def cpu_seconds(pid):
    """User plus system CPU time of a process so far, in seconds."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as stream:
        fields = stream.read().rpartition(')')[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def reference_cpu_ms():
    """CPU milliseconds of this thread for a fixed pure-Python and small-numpy workload.

    The median of 3 after one untimed round (which pays numpy's first-call costs), and this
    thread's time only: the monitor's DDS threads are busy with discovery at times and would
    count in the process's time.
    """
    import numpy as np

    weights = np.linspace(-1.0, 1.0, 400 * 300).reshape(400, 300)
    row = np.linspace(0.0, 1.0, 400)
    timings = []
    for _ in range(4):
        start = time.thread_time()
        total = 0.0
        for i in range(60000):
            total += math.sin(i * 1e-3) * math.cos(i * 2e-3)
        for _ in range(600):
            total += float(np.tanh(row @ weights).sum())
        timings.append((time.thread_time() - start) * 1e3)
    return round(sorted(timings[1:])[1], 2)


def steal_share(start):
    """Share of all CPU time since ``start`` (a :func:`cpu_ticks` reading) that was stolen."""
    total, steal = cpu_ticks()
    return round((steal - start[1]) / max(total - start[0], 1), 3)


def cpu_ticks():
    """``(busy + idle, steal)`` jiffies of all CPUs so far, from /proc/stat."""
    with open('/proc/stat', encoding='ascii') as stream:
        values = [int(v) for v in stream.readline().split()[1:]]
    return sum(values[:8]), values[7]


class Monitor:
    """The benchmark's own node: the newest /sim/status and when each step was seen."""

    def __init__(self):
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.qos import DurabilityPolicy
        from rclpy.qos import QoSProfile
        from rclpy.qos import ReliabilityPolicy
        from usv_formation_msgs.msg import SimStatus

        self.rclpy = rclpy
        rclpy.init()
        self.node = rclpy.create_node('bench_graph')
        self.status = None
        self.seen = {}
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(SimStatus, '/sim/status', self._on_status, latched)
        # One executor, the node added once: rclpy.spin_once(node) adds and removes the node
        # on every call, which cost this process about 0.6 ms of CPU per sample, taken from
        # the two cores the measured graph runs on.
        self.executor = EventsExecutor()
        self.executor.add_node(self.node)

    def _on_status(self, msg):
        self.status = msg
        self.seen.setdefault(msg.step, time.monotonic())

    def watch_states(self, ids):
        """Keep the newest /<id>/state of each of ``ids`` (as bytes: cheap per sample)."""
        from usv_formation_msgs.msg import VesselState
        from usv_graph.qos import STATE_QOS
        from usv_graph.topics import state_topic

        self.states = {}
        self.state_readers = [self.node.create_subscription(
            VesselState, state_topic(vid), lambda data, v=vid: self.states.__setitem__(v, data),
            STATE_QOS, raw=True) for vid in ids]

    def unwatch_states(self):
        """Destroy the state readers; return ``{id: VesselState}`` of the newest states."""
        from rclpy.serialization import deserialize_message
        from usv_formation_msgs.msg import VesselState

        for reader in self.state_readers:
            self.node.destroy_subscription(reader)
        self.state_readers = []
        return {vid: deserialize_message(data, VesselState) for vid, data in self.states.items()}

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown()

    def reset(self):
        self.status = None
        self.seen = {}

    def spin_until(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise RuntimeError('benchmark run did not finish in time')
            self.executor.spin_once(timeout_sec=0.1)


def finish(monitor, result, out):
    """Write ``result`` (with the load average now) as JSON to ``out``; stop the monitor."""
    write_result(result, out)
    monitor.close()
    return 0


def write_result(result, out):
    """Write ``result``, its ``machine`` given the load average now, as JSON to ``out``."""
    result['machine']['load_average_end'] = os.getloadavg()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(result, indent=2) + '\n')
    print(f'wrote {out}')


def lease_ros_domain(name):
    """Run on a ROS_DOMAIN_ID no other run on this machine holds, as the tests do.

    The lease (usv_tools.domain_lease) is held until this process exits; an environment that
    sets ROS_DOMAIN_ID keeps it. Discovery stays on this host.
    """
    if 'ROS_DOMAIN_ID' not in os.environ:
        from usv_tools.domain_lease import lease_domain

        _LEASES.append(lease_domain(name))
        os.environ['ROS_DOMAIN_ID'] = str(_LEASES[-1].domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def start_simulator_and_manager(run, monitor, formation_path, *sim_params):
    """Start the simulator (``-p`` texts ``sim_params``), then the manager; return both.

    The monitor matches the simulator's status before the manager starts: a fast graph runs
    its samples in well under a second, and a monitor that matched later could miss the run.
    """
    sim = run.start('usv_sim', 'simulator', '--ros-args', '-p', f'formation:={formation_path}',
                    *(arg for param in sim_params for arg in ('-p', param)))
    wait_started(sim, 'simulator: mode=')
    monitor.spin_until(lambda: monitor.status is not None, 60.0)
    manager = run.start('usv_manager', 'manager', '--ros-args', '-p',
                        f'formation:={formation_path}')
    wait_started(manager, 'formation manager:')
    return sim, manager


def wait_started(process, text, timeout=60.0):
    """Block until the process logs ``text``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in process.log.read_text(errors='replace'):
            return
        time.sleep(0.05)
    raise RuntimeError(f'{process.log} does not show {text!r}')


def trajectory_error(formation_path, states, steps):
    """Largest distance (m) of ``states`` (``{id: VesselState}``) from the evaluator's.

    The offline evaluator (usv_policy.rollout.run_formation with the classical law) runs the
    same formation towards the benchmark's goal; each vessel's state is compared with the
    evaluator's at the state's own step (a vessel lost early is compared where it stopped).
    """
    import numpy as np
    from usv_formation import classical
    from usv_formation.formation import load_formation
    from usv_formation.kinematics import VesselLimits
    from usv_policy.rollout import run_formation

    formation = load_formation(formation_path)
    limits = VesselLimits.from_yaml(ROOT / 'params' / 'vessels.yaml')
    expected = run_formation(formation, GOAL, classical.ClassicalController(formation, limits),
                             limits, steps)
    columns = {spec.id: i for i, spec in enumerate(formation.vessels)}
    return max(float(np.hypot(msg.x - expected[msg.step, columns[vid], 0],
                              msg.y - expected[msg.step, columns[vid], 1]))
               for vid, msg in states.items())


def run_graph(monitor, formation_path, ids, host, mode, steps, controller, duration=None,
              sim_params=(), check_trajectory=False):
    """One run; returns (status, steps per second, rss of the policy processes, CPU, error).

    ``error`` is :func:`trajectory_error` with ``check_trajectory``, else None.

    CPU is the milliseconds of CPU time per sample of the simulator, the manager and the
    policy processes together, between sample 10 and the end: unlike the rate it does not
    depend on what else the machine runs, so it shows where a step's cost goes.
    """
    monitor.reset()
    if check_trajectory:
        monitor.watch_states(ids)
    run = Run()
    try:
        sim, manager = start_simulator_and_manager(
            run, monitor, formation_path, f'goal:=[{GOAL[0]},{GOAL[1]}]', f'mode:={mode}',
            f'max_steps:={steps}', 'rate_factor:=1.0', *sim_params)
        policies = []
        if host == 'fleet':
            policies.append(run.start('usv_policy', 'fleet', '--ros-args', '-p',
                                      f'formation:={formation_path}', '-p',
                                      f'controller:={controller}'))
        else:
            for i, vid in enumerate(ids):
                policies.append(run.start('usv_policy', 'leader' if i == 0 else 'follower',
                                          '--ros-args', '-p', f'vessel_id:={vid}', '-p',
                                          f'controller:={controller}'))
        timeout = (duration or 0) * 1.5 + 600.0
        groups = {'simulator': [sim], 'manager': [manager], 'policies': policies,
                  'benchmark': [SimpleNamespace(pid=os.getpid())]}
        monitor.spin_until(lambda: monitor.status is not None and monitor.status.step >= 10,
                           timeout)
        cpu_start = {name: sum(cpu_seconds(p.pid) for p in group)
                     for name, group in groups.items()}
        step_start = monitor.status.step
        monitor.spin_until(lambda: monitor.status.done, timeout)
        memory = [rss_mb(p.pid) for p in policies]
        samples = max(monitor.status.step - step_start, 1)
        cpu = {name: round(1e3 * (sum(cpu_seconds(p.pid) for p in group) - cpu_start[name])
                           / samples, 3) for name, group in groups.items()}
        seen = monitor.seen
        first = min(k for k in seen if k >= 10)
        if monitor.status.step - first < 10:
            raise RuntimeError(f'the monitor saw only samples {sorted(seen)} of the run')
        rate = (monitor.status.step - first) / max(seen[monitor.status.step] - seen[first], 1e-9)
        error = None
        if check_trajectory:
            # The last sample's states come in the burst of its status; nothing follows them.
            settle = time.monotonic() + 1.0
            monitor.spin_until(lambda: time.monotonic() > settle and all(
                v in monitor.states for v in ids), 10.0)
            error = trajectory_error(formation_path, monitor.unwatch_states(), steps)
        return monitor.status, rate, memory, cpu, error
    finally:
        run.stop()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=600.0,
                        help='realtime run length in seconds (the issue asks for 600); '
                        '0 skips the realtime run')
    parser.add_argument('--steps', type=int, default=1000, help='lockstep samples per run')
    parser.add_argument('--sizes', default='3,6,12,24')
    parser.add_argument('--formations', default='',
                        help='comma-separated formation files to run in lockstep as well')
    parser.add_argument('--controller', default='classical', choices=('classical', 'ddpg'),
                        help='controller of every policy node (ddpg: the actors in models/)')
    parser.add_argument('--hosts', default='processes,fleet',
                        help="comma-separated hosts of the lockstep runs: 'processes' (one "
                        "per vessel) and/or 'fleet' (the fleet host)")
    parser.add_argument('--sim-param', action='append', default=[], metavar='NAME:=VALUE',
                        help='an extra simulator parameter of every run (repeatable)')
    parser.add_argument('--check-trajectory', action='store_true',
                        help="compare each lockstep run's last states with the offline "
                        "evaluator's (classical controller)")
    parser.add_argument('--out', default=str(ROOT / 'output' / 'bench_graph.json'))
    args = parser.parse_args()
    if args.check_trajectory and args.controller != 'classical':
        parser.error('--check-trajectory compares with the classical evaluator')
    lease_ros_domain('bench_graph')
    monitor = Monitor()
    result = {'machine': {'cpus': os.cpu_count(), 'platform': platform.platform(),
                          'python': sys.version.split()[0],
                          'load_average_start': os.getloadavg()},
              'lockstep': [], 'realtime': None}
    result['controller'] = args.controller
    out_dir = ROOT / 'output' / 'bench_formations'
    runs = []
    for size in (int(s) for s in args.sizes.split(',') if s):
        runs.append((tree_formation(size, out_dir / f'tree{size}.yaml'),
                     [f'usv{i}' for i in range(size)]))
    for name in (n for n in args.formations.split(',') if n):
        vessels = yaml.safe_load((ROOT / name).read_text())['vessels']
        runs.append((ROOT / name, [vessel['id'] for vessel in vessels]))
    result['sim_params'] = args.sim_param
    for path, ids in runs:
        for host in (h for h in args.hosts.split(',') if h):
            reference = reference_cpu_ms()
            ticks = cpu_ticks()
            status, rate, memory, cpu, error = run_graph(
                monitor, path, ids, host, 'lockstep', args.steps, args.controller,
                sim_params=args.sim_param, check_trajectory=args.check_trajectory)
            missing = sum(c.missing for c in status.vessels)
            entry = {'formation': path.stem, 'vessels': len(ids), 'host': host,
                     'steps': status.step,
                     'steps_per_s': round(rate, 1), 'missing': missing,
                     'rss_mb_per_process': [round(m, 1) for m in memory],
                     'cpu_ms_per_step': cpu, 'reference_cpu_ms': reference,
                     'steal_share': steal_share(ticks)}
            if error is not None:
                entry['trajectory_max_error_m'] = error
            result['lockstep'].append(entry)
            print(json.dumps(entry), flush=True)
    if args.duration > 0:
        case3 = ROOT / 'params' / 'formations' / 'case3.yaml'
        steps = int(args.duration)
        reference = reference_cpu_ms()
        ticks = cpu_ticks()
        status, _, memory, cpu, _ = run_graph(monitor, case3, [f'usv{i}' for i in range(6)],
                                              'processes', 'realtime', steps, args.controller,
                                              args.duration)
        result['realtime'] = {
            'formation': 'case3', 'rate_factor': 1.0, 'duration_s': args.duration,
            'steps': status.step, 'latency_p50_ms': status.latency_p50_ms,
            'latency_p99_ms': status.latency_p99_ms, 'latency_max_ms': status.latency_max_ms,
            'missed_steps': sum(c.missing for c in status.vessels),
            'rejected': sum(c.rejected_step + c.rejected_nonfinite for c in status.vessels),
            'rss_mb_per_process': [round(m, 1) for m in memory], 'cpu_ms_per_step': cpu,
            'reference_cpu_ms': reference, 'steal_share': steal_share(ticks)}
        print(json.dumps(result['realtime']), flush=True)
    return finish(monitor, result, args.out)


if __name__ == '__main__':
    sys.exit(main())
