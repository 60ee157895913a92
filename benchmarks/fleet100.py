"""The 100-vessel fleet in realtime at 1 Hz (a benchmark, not a test); writes output/fleet100.json.

::

    source activate.sh
    python benchmarks/fleet100.py                        # 600 s, 2 fleet hosts, DDPG
    python benchmarks/fleet100.py --duration 90 --fleet-hosts 1 --controller classical

Runs ``ros2 run usv_tools mission`` with params/formations/fleet100.yaml (goal straight
ahead, so that a 600 s run stays on course), ``--fleet --fleet-hosts N --mode realtime
--rate-factor 1.0 --max-steps <duration>``, on a ROS domain leased here, and watches it:

* from the simulator's latched ``/sim/status`` (this benchmark's own node): the final
  state->command latency p50, p99 and max (the simulator's histogram of every state
  publication -> command arrival), the missed steps (commands not there when the sample
  time was up, summed over the vessels) and the vessels the simulator stopped simulating;
* from /proc, every sample period: each process of the mission (recorder, manager,
  simulator, fleet hosts) RSS, PSS and USS (``benchmarks/memory.py``), and its CPU time,
  reported per sample between sample 10 and the end, as bench_graph.py does;
* the bag's size on disk, and the mission's exit code and output directory.
"""

import argparse
import json
import os
from pathlib import Path
import platform
import subprocess
import sys
import time

from bench_graph import cpu_seconds
from bench_graph import cpu_ticks
from bench_graph import lease_ros_domain
from bench_graph import Monitor
from bench_graph import reference_cpu_ms
from bench_graph import ROOT
from bench_graph import steal_share
from bench_graph import write_result
from memory import memory_mb

FORMATION = 'params/formations/fleet100.yaml'


def mission_processes(mission_pid):
    """``{name: pid}`` of the node processes the mission runner started (its children)."""
    found = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat', encoding='ascii') as stream:
                ppid = int(stream.read().rpartition(')')[2].split()[1])
            if ppid != mission_pid:
                continue
            with open(f'/proc/{entry}/cmdline', 'rb') as stream:
                argv = stream.read().decode(errors='replace').split('\0')
        except (OSError, ValueError):
            continue
        name = process_name(argv)
        # 'ros2': the workspace's shim, not yet replaced by the node (os.execv).
        if name != 'ros2':
            found[name] = int(entry)
    return found


def process_name(argv):
    """Return the node name of a ``ros2 run`` command line: its executable or its rename."""
    name = Path(argv[1] if 'python' in Path(argv[0]).name else argv[0]).name
    for arg in argv:
        if arg.startswith('fleet:__node:='):
            return arg.split(':=', 1)[1]
    return name


def directory_mb(path):
    """Size of the files under ``path`` in MB."""
    return sum(f.stat().st_size for f in Path(path).rglob('*') if f.is_file()) / 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=int, default=600, help='samples (s at 1 Hz)')
    parser.add_argument('--fleet-hosts', type=int, default=2)
    parser.add_argument('--controller', default='ddpg', choices=('ddpg', 'classical'))
    parser.add_argument('--ready-timeout', type=float, default=300.0,
                        help="the mission's --ready-timeout (100 nodes start slowly)")
    parser.add_argument('--out', default=str(ROOT / 'output' / 'fleet100.json'))
    args = parser.parse_args()
    lease_ros_domain('fleet100')
    output = ROOT / 'output' / f'fleet100_run-{os.getpid()}'
    command = ['ros2', 'run', 'usv_tools', 'mission', '--formation', FORMATION, '--fleet',
               '--fleet-hosts', str(args.fleet_hosts), '--mode', 'realtime', '--rate-factor',
               '1.0', '--max-steps', str(args.duration), '--controller', args.controller,
               '--ready-timeout', str(args.ready_timeout), '--output', str(output),
               '--domain-id', os.environ['ROS_DOMAIN_ID']]
    result = {'command': ' '.join(command), 'formation': FORMATION,
              'fleet_hosts': args.fleet_hosts, 'controller': args.controller,
              'duration_s': args.duration, 'output': str(output),
              'machine': {'cpus': os.cpu_count(), 'platform': platform.platform(),
                          'python': sys.version.split()[0],
                          'load_average_start': os.getloadavg(),
                          'reference_cpu_ms': reference_cpu_ms()}}
    monitor = Monitor()
    log = ROOT / 'output' / f'fleet100_mission-{os.getpid()}.log'
    log.parent.mkdir(parents=True, exist_ok=True)
    ticks = cpu_ticks()
    started = time.monotonic()
    with open(log, 'w', encoding='utf-8') as stream:
        mission = subprocess.Popen(command, cwd=ROOT, stdout=stream, stderr=subprocess.STDOUT,
                                   stdin=subprocess.DEVNULL)
    samples, processes = [], {}
    cpu_start = cpu_end = step_start = step_end = None
    try:
        while mission.poll() is None:
            monitor.executor.spin_once(timeout_sec=1.0)
            monitor.seen.clear()
            status = monitor.status
            if status is None or status.done:
                continue
            try:
                processes.update(mission_processes(mission.pid))
                samples.append({'step': status.step,
                                'memory_mb': {name: memory_mb(pid)
                                              for name, pid in processes.items()}})
                cpu = {name: cpu_seconds(pid) for name, pid in processes.items()}
            except OSError:
                continue
            if cpu_start is None and status.step >= 10:
                cpu_start, step_start = cpu, status.step
            elif cpu_start is not None:
                cpu_end, step_end = cpu, status.step
    finally:
        if mission.poll() is None:
            mission.terminate()
        mission.wait()
    status = monitor.status
    result['mission_exit_code'] = mission.returncode
    result['mission_log'] = str(log)
    result['wall_s'] = round(time.monotonic() - started, 1)
    result['steal_share'] = steal_share(ticks)
    if status is not None:
        result.update({
            'steps': status.step, 'reason': status.reason,
            'latency_p50_ms': status.latency_p50_ms, 'latency_p99_ms': status.latency_p99_ms,
            'latency_max_ms': status.latency_max_ms,
            'missed_steps': sum(c.missing for c in status.vessels),
            'vessels_not_simulated': sorted(c.id for c in status.vessels if not c.active),
            'safe_fallback': sum(c.safe_fallback for c in status.vessels),
            'rejected': sum(c.rejected_step + c.rejected_nonfinite for c in status.vessels)})
    if cpu_end is not None and step_end > step_start:
        result['cpu_ms_per_sample'] = {
            name: round(1e3 * (cpu_end[name] - cpu_start[name]) / (step_end - step_start), 2)
            for name in cpu_start if name in cpu_end}
    if samples:
        names = samples[-1]['memory_mb']
        result['memory_mb_last'] = samples[-1]['memory_mb']
        result['rss_mb_max'] = {
            name: max(s['memory_mb'][name]['rss'] for s in samples if name in s['memory_mb'])
            for name in names}
    result['bag_mb'] = round(directory_mb(output / 'bag'), 1) if (output / 'bag').exists() else 0
    print(json.dumps({k: v for k, v in result.items() if k != 'machine'}, indent=1))
    write_result(result, args.out)
    monitor.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
