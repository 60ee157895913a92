"""Shutdown timings (a script, not a test); writes output/shutdown_times.json.

::

    source activate.sh
    python benchmarks/shutdown_times.py --runs 5

1. The mission runner (``ros2 run usv_tools mission``, as ``make run`` starts it: case3,
   lockstep, DDPG actors, one process per vessel) stopped by SIGINT (a terminal's Ctrl-C)
   or SIGTERM a few seconds into its run: the wall time from the signal to the runner's
   exit, its exit code, and the per-stage times it prints (graph, recorder).
2. Every node of the graph started directly (simulator, manager, six policy processes, a
   fleet host with one vessel that waits to join, a recorder) and signalled at once with
   SIGINT or SIGTERM: each process's exit code and its time from the signal to its exit.
"""

import argparse
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import time

from bench_graph import lease_ros_domain
from bench_graph import Monitor
from bench_graph import ROOT
from bench_graph import Run
from bench_graph import start_simulator_and_manager
from bench_graph import wait_started

SIGNALS = {'SIGINT': signal.SIGINT, 'SIGTERM': signal.SIGTERM}
_GRAPH_LINE = re.compile(r'(\d+) of (\d+) processes exited by themselves within ([\d.]+) s')
_RECORDER_LINE = re.compile(r'the recorder closed the bag and exited ([\d.]+) s after')


def mission_run(signum, output):
    """Start the mission runner, signal it after the run has started; return the timings."""
    process = subprocess.Popen(
        ['ros2', 'run', 'usv_tools', 'mission', '--formation', 'params/formations/case3.yaml',
         '--goal', '250,100000', '--max-steps', '100000', '--mode', 'lockstep',
         '--controller', 'ddpg', '--models', 'models', '--output', str(output)],
        cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, start_new_session=True)
    lines = []
    deadline = time.monotonic() + 180.0
    progress = 0
    for line in process.stdout:
        lines.append(line.rstrip('\n'))
        progress += line.startswith('[mission] step ')
        if progress >= 3 or time.monotonic() > deadline:
            break
    # Only the runner: a terminal's Ctrl-C reaches its foreground process group, and the
    # runner starts every node in a new process group (setsid).
    signalled = time.monotonic()
    process.send_signal(signum)
    last_line = signalled
    for line in process.stdout:
        lines.append(line.rstrip('\n'))
        last_line = time.monotonic()
    process.wait(120.0)
    total = time.monotonic() - signalled
    text = '\n'.join(lines)
    graph = _GRAPH_LINE.search(text)
    recorder = _RECORDER_LINE.search(text)
    return {'exit_code': process.returncode, 'total_s': round(total, 2),
            'graph_s': float(graph.group(3)) if graph else None,
            'graph_exited_by_themselves': f'{graph.group(1)} of {graph.group(2)}' if graph
            else None,
            'recorder_s': float(recorder.group(1)) if recorder else None,
            # From the runner's last line of output to its exit: its own teardown.
            'last_line_to_exit_s': round(total - (last_line - signalled), 2),
            'killed': [line for line in lines if 'SIGKILL' in line]}


def nodes_run(signum, bag):
    """Start every kind of node, signal them all at once; name -> (exit code, seconds)."""
    # A monitor of its own: one kept from the previous run could still hold a status of
    # the previous simulator, and date this run's start by it.
    monitor = Monitor()
    run = Run(ROOT / 'output' / 'shutdown_logs')
    formation = ROOT / 'params' / 'formations' / 'case3.yaml'
    try:
        sim, manager = start_simulator_and_manager(run, monitor, formation,
                                                   'goal:=[250.0,100000.0]', 'max_steps:=100000')
        recorder = run.start('usv_tools', 'recorder', '--ros-args', '-p', f'output:={bag}',
                             '-p', 'all:=true')
        wait_started(recorder, 'recording all topics')
        named = {'simulator': sim, 'manager': manager, 'recorder': recorder}
        for i in range(6):
            named[f'usv{i}'] = run.start('usv_policy', 'leader' if i == 0 else 'follower',
                                         '--ros-args', '-p', f'vessel_id:=usv{i}', '-p',
                                         'controller:=ddpg')
        named['fleet'] = run.start('usv_policy', 'fleet', '--ros-args', '-p',
                                   'vessel_ids:=[usv9]', '-p', 'controller:=ddpg')
        # Every node past its start-up (a signal that comes while a process still imports
        # its modules finds Python's default handlers), then 200 samples of this run.
        for name, process in named.items():
            wait_started(process, {'simulator': 'simulator: mode=', 'manager':
                                   'formation manager:', 'recorder': 'recording all topics',
                                   'fleet': 'hosting 1 policy nodes'}.get(
                                       name, f'{name}: from the roster'), 300.0)
        start = monitor.status.step
        monitor.spin_until(lambda: monitor.status.step >= start + 200, 300.0)
        signalled = time.monotonic()
        for process in named.values():
            os.killpg(process.pid, signum)
        result = {}
        waiting = dict(named)
        while waiting and time.monotonic() - signalled < 30.0:
            for name, process in list(waiting.items()):
                if process.poll() is not None:
                    result[name] = {'exit_code': process.returncode,
                                    's': round(time.monotonic() - signalled, 2)}
                    del waiting[name]
            time.sleep(0.01)
        for name in waiting:
            result[name] = {'exit_code': None, 's': None}
        return result
    finally:
        run.stop()
        monitor.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=5, help='runs per signal and part')
    parser.add_argument('--parts', default='mission,nodes')
    parser.add_argument('--signals', default='SIGINT,SIGTERM')
    parser.add_argument('--out', default=str(ROOT / 'output' / 'shutdown_times.json'))
    args = parser.parse_args()
    lease_ros_domain('shutdown_times')
    result = {'load_average_start': os.getloadavg(), 'mission': {}, 'nodes': {}}
    parts = args.parts.split(',')
    with tempfile.TemporaryDirectory(prefix='shutdown_times_') as scratch:
        for name, signum in SIGNALS.items():
            if name not in args.signals.split(','):
                continue
            for run in range(args.runs):
                if 'mission' in parts:
                    # The runner leases its own domain.
                    entry = mission_run(signum, Path(scratch) / f'mission-{name}-{run}')
                    result['mission'].setdefault(name, []).append(entry)
                    print(json.dumps({'mission': name, **entry}), flush=True)
                if 'nodes' in parts:
                    entry = nodes_run(signum, Path(scratch) / f'bag-{name}-{run}')
                    result['nodes'].setdefault(name, []).append(entry)
                    print(json.dumps({'nodes': name, **entry}), flush=True)
    result['load_average_end'] = os.getloadavg()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + '\n')
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
