"""Resident memory of the policy processes and fleet hosts (a benchmark, not a test).

::

    source activate.sh
    python benchmarks/memory.py                                 # this worktree
    python benchmarks/memory.py --compare /work/main            # and another checkout

Writes output/memory.json. For each workspace (this checkout, and ``--compare`` ones, each
run with the environment its own ``activate.sh`` sets, one after the other in the same run):

* one policy process per kind, leader and follower, with the ``ddpg`` and the ``classical``
  controller, in a lockstep run of ``--steps`` samples of params/formations/case3.yaml (the
  other vessels' processes run too; the figure is the kind's mean);
* the fleet host (``ros2 run usv_policy fleet``) of a tree of 1, 6, 24, 48 and 100 vessels
  (bench_graph's binary tree up to 48, params/formations/fleet100.yaml for 100), ddpg, in a
  lockstep run of ``--steps`` samples.

Every figure is taken after the run's last sample, the processes still up: RSS (resident
pages, shared ones included), PSS (shared pages split between the processes that map them)
and USS (pages of this process alone: what one more process costs) from
``/proc/<pid>/smaps_rollup``, and the threads. ``--mappings`` adds the largest resident
mappings (file or [heap], [anon]) of one DDPG follower, which say what holds its memory.
"""

import argparse
from collections import defaultdict
import json
import os
import platform
import subprocess
import sys

from bench_graph import lease_ros_domain
from bench_graph import Monitor
from bench_graph import ROOT
from bench_graph import Run
from bench_graph import start_simulator_and_manager
from bench_graph import tree_formation
from bench_graph import wait_started
from bench_graph import write_result
import yaml

SIZES = (1, 6, 24, 48, 100)
FLEET100 = ROOT / 'params' / 'formations' / 'fleet100.yaml'


def memory_mb(pid):
    """``{'rss', 'pss', 'uss', 'threads'}`` of a process: MB from its smaps_rollup."""
    fields = {}
    with open(f'/proc/{pid}/smaps_rollup', encoding='ascii') as stream:
        for line in stream:
            parts = line.split()
            if len(parts) == 3 and parts[2] == 'kB':
                fields[parts[0].rstrip(':')] = int(parts[1]) / 1024.0
    with open(f'/proc/{pid}/status', encoding='ascii') as stream:
        threads = next(int(line.split()[1]) for line in stream if line.startswith('Threads:'))
    return {'rss': round(fields['Rss'], 1), 'pss': round(fields['Pss'], 1),
            'uss': round(fields['Private_Clean'] + fields['Private_Dirty'], 1),
            'threads': threads}


def mappings(pid, top=12):
    """Return the ``top`` mappings of a process by resident MB: ``[(name, rss, private)]``."""
    rss, private = defaultdict(float), defaultdict(float)
    name = None
    with open(f'/proc/{pid}/smaps', encoding='ascii', errors='replace') as stream:
        for line in stream:
            parts = line.split()
            if '-' in parts[0] and len(parts) >= 5 and ':' in parts[3]:
                path = parts[5] if len(parts) > 5 else '[anon]'
                name = os.path.basename(path) if path.startswith('/') else path
            elif parts[0] == 'Rss:':
                rss[name] += int(parts[1]) / 1024.0
            elif parts[0] in ('Private_Clean:', 'Private_Dirty:'):
                private[name] += int(parts[1]) / 1024.0
    ranked = sorted(rss, key=rss.get, reverse=True)[:top]
    return [(n, round(rss[n], 1), round(private[n], 1)) for n in ranked]


def workspace_env(checkout):
    """Return the environment ``checkout``'s activate.sh sets (its install, its venv)."""
    text = subprocess.run(['bash', '-c', f'source {checkout}/activate.sh >/dev/null && env -0'],
                          check=True, capture_output=True).stdout.decode()
    env = dict(item.split('=', 1) for item in text.split('\0') if '=' in item)
    env['ROS_DOMAIN_ID'] = os.environ['ROS_DOMAIN_ID']
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']
    return env


def lockstep(monitor, env, formation, policies, steps):
    """Run ``policies`` (``[(name, ros2 run args)]``) with the graph; return their memory.

    The policies start first and the graph once each has built its nodes: 100 DDPG nodes
    take longer to build than a lockstep run waits for a vessel's commands.
    """
    monitor.reset()
    run = Run(ROOT / 'output' / 'memory_logs', env)
    try:
        started = [(name, run.start(*args)) for name, args in policies]
        for name, process in started:
            wait_started(process, 'hosting ' if name == 'fleet' else 'policy node:', 600.0)
        start_simulator_and_manager(run, monitor, formation, 'goal:=[250.0,100000.0]',
                                    'mode:=lockstep', f'max_steps:={steps}')
        monitor.spin_until(lambda: monitor.status is not None and monitor.status.done, 900.0)
        figures = [(name, memory_mb(p.pid)) for name, p in started]
        missing = sum(c.missing for c in monitor.status.vessels)
        return figures, missing, {name: p.pid for name, p in started}, run
    except BaseException:
        run.stop()
        raise


def mean_by_kind(figures):
    """``{kind: {'rss', 'pss', 'uss', 'threads', 'processes'}}`` means over the processes."""
    kinds = defaultdict(list)
    for name, values in figures:
        kinds[name].append(values)
    return {kind: {key: round(sum(v[key] for v in rows) / len(rows), 1)
                   for key in ('rss', 'pss', 'uss', 'threads')} | {'processes': len(rows)}
            for kind, rows in kinds.items()}


def measure(monitor, env, steps, sizes, show_mappings, per_vessel=True):
    """Every figure of one workspace (``per_vessel``: with the per-vessel processes)."""
    result = {'per_vessel_process': {}, 'fleet_host': []}
    case3 = ROOT / 'params' / 'formations' / 'case3.yaml'
    ids = [v['id'] for v in yaml.safe_load(case3.read_text())['vessels']]
    for controller in ('ddpg', 'classical') if per_vessel else ():
        policies = [('leader' if i == 0 else 'follower',
                     ['usv_policy', 'leader' if i == 0 else 'follower', '--ros-args', '-p',
                      f'vessel_id:={vid}', '-p', f'controller:={controller}'])
                    for i, vid in enumerate(ids)]
        figures, missing, pids, run = lockstep(monitor, env, case3, policies, steps)
        try:
            result['per_vessel_process'][controller] = mean_by_kind(figures)
            result['per_vessel_process'][controller]['missing'] = missing
            if show_mappings and controller == 'ddpg':
                result['ddpg_follower_mappings_mb'] = [
                    {'mapping': n, 'rss': r, 'private': p}
                    for n, r, p in mappings(pids['follower'])]
        finally:
            run.stop()
        print(json.dumps({controller: result['per_vessel_process'][controller]}), flush=True)
    for size in sizes:
        formation = FLEET100 if size == 100 else tree_formation(
            size, ROOT / 'output' / 'bench_formations' / f'tree{size}.yaml')
        policies = [('fleet', ['usv_policy', 'fleet', '--ros-args', '-p',
                               f'formation:={formation}', '-p', 'controller:=ddpg'])]
        figures, missing, _, run = lockstep(monitor, env, formation, policies, steps)
        run.stop()
        result['fleet_host'].append({'vessels': size, 'missing': missing, **figures[0][1]})
        print(json.dumps(result['fleet_host'][-1]), flush=True)
    return result


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=30, help='lockstep samples per run')
    parser.add_argument('--sizes', default=','.join(map(str, SIZES)),
                        help='fleet host vessel counts')
    parser.add_argument('--compare', action='append', default=[], metavar='CHECKOUT',
                        help='another checkout (with its own ros_ws/install) to measure too')
    parser.add_argument('--per-vessel', action=argparse.BooleanOptionalAction, default=True,
                        help='measure the per-vessel policy processes too')
    parser.add_argument('--mappings', action='store_true',
                        help="list a DDPG follower's largest resident mappings")
    parser.add_argument('--out', default=str(ROOT / 'output' / 'memory.json'))
    args = parser.parse_args()
    lease_ros_domain('memory')
    monitor = Monitor()
    sizes = [int(s) for s in args.sizes.split(',') if s]
    result = {'machine': {'cpus': os.cpu_count(), 'platform': platform.platform(),
                          'python': sys.version.split()[0],
                          'load_average_start': os.getloadavg()},
              'steps': args.steps, 'workspaces': {}}
    try:
        for checkout in [str(ROOT)] + args.compare:
            print(f'== {checkout}', flush=True)
            result['workspaces'][checkout] = measure(monitor, workspace_env(checkout),
                                                     args.steps, sizes, args.mappings,
                                                     args.per_vessel)
    finally:
        monitor.close()
    write_result(result, args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
