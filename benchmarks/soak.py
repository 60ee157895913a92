"""Soak of the node graph (a benchmark, not a test); writes output/soak-<n>.json and .png.

::

    source activate.sh
    nice -n 10 python benchmarks/soak.py --formation params/formations/case3.yaml
    nice -n 10 python benchmarks/soak.py --formation params/formations/soak24.yaml

One lockstep run of ``--samples`` samples (86,400: 24 h of simulated time at T = 1 s) of the
simulator, the manager and the fleet host (``ros2 run usv_policy fleet``) with the shipped
DDPG actors (``models/``). The goal lies 10,000 km ahead of the leader on its initial
heading, so the leader never reaches it (5 m/s for 24 h is 432 km): the run ends at
``max_steps`` = ``--samples``, on a straight course. Every ``--every`` samples it records the
resident memory (VmRSS from /proc/<pid>/status) of the three processes, their CPU time and the
simulator's counters from ``/sim/status`` (missing, refused and safe commands), and it
rewrites the JSON, so that a run stopped early (``--wall-limit``, SIGINT) keeps its samples.
The summary gives each process's RSS growth from ``--warmup`` samples to the last record.
"""

import argparse
import json
import math
import os
from pathlib import Path
import platform
import signal
import sys
import time

from bench_graph import cpu_seconds
from bench_graph import lease_ros_domain
from bench_graph import Monitor
from bench_graph import reference_cpu_ms
from bench_graph import ROOT
from bench_graph import rss_mb
from bench_graph import Run
from bench_graph import start_simulator_and_manager
import yaml

PROCESSES = ('simulator', 'manager', 'fleet')


def far_goal(formation_path):
    """Return the point 10,000 km ahead of the leader along its initial heading, as [x, y]."""
    from usv_formation.formation import load_formation

    x, y, _, heading = load_formation(formation_path).initial_state()[0]
    return [float(x + 1e7 * math.cos(heading)), float(y + 1e7 * math.sin(heading))]


def record(step, started, processes, status):
    """One row: sample, wall s, RSS MB and CPU s per process, the simulator's counters."""
    counters = status.vessels
    return {'sample': step, 'wall_s': round(time.monotonic() - started, 1),
            'rss_mb': {name: round(rss_mb(p.pid), 2) for name, p in processes.items()},
            'cpu_s': {name: round(cpu_seconds(p.pid), 1) for name, p in processes.items()},
            'missing': sum(c.missing for c in counters),
            'rejected': sum(c.rejected_step + c.rejected_nonfinite for c in counters),
            'safe_fallback': sum(c.safe_fallback for c in counters),
            'active': sum(c.active for c in counters)}


def summary(rows, warmup):
    """RSS growth per process from the first record at or after ``warmup`` to the last."""
    after = [row for row in rows if row['sample'] >= warmup]
    if len(after) < 2:
        return {}
    first, last = after[0], after[-1]
    return {name: {'from_sample': first['sample'], 'to_sample': last['sample'],
                   'rss_mb_from': first['rss_mb'][name], 'rss_mb_to': last['rss_mb'][name],
                   'growth_percent': round(100.0 * (last['rss_mb'][name]
                                                    / first['rss_mb'][name] - 1.0), 2),
                   'rss_mb_max': max(row['rss_mb'][name] for row in after)}
            for name in PROCESSES}


def plot(result, path):
    """RSS of every process against the sample, one line each, the warm-up marked."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    rows = result['records']
    figure, axes = plt.subplots(figsize=(9, 4.5))
    for name in PROCESSES:
        axes.plot([r['sample'] for r in rows], [r['rss_mb'][name] for r in rows], label=name)
    axes.axvline(result['warmup'], color='grey', linestyle=':', label='warm-up end')
    axes.set_xlabel('sample (1 s of simulated time each)')
    axes.set_ylabel('resident memory (MB)')
    reached = rows[-1]['sample'] if rows else 0
    missed = rows[-1]['missing'] if rows else 0
    axes.set_title(f"soak, {result['formation']} ({result['vessels']} vessels, fleet host): "
                   f"{reached} of {result['samples']} samples, {missed} missed")
    axes.set_ylim(bottom=0)
    axes.grid(alpha=0.3)
    axes.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--formation', default='params/formations/case3.yaml')
    parser.add_argument('--samples', type=int, default=86400)
    parser.add_argument('--every', type=int, default=500, help='samples between records')
    parser.add_argument('--warmup', type=int, default=5000,
                        help='sample from which the RSS growth is reported')
    parser.add_argument('--lockstep-timeout', type=float, default=30.0,
                        help="the simulator's lockstep_timeout (its default: 30 s)")
    parser.add_argument('--wall-limit', type=float, default=0.0,
                        help='stop after this many wall seconds (0: run to the end)')
    parser.add_argument('--out', default='', help='JSON path (default output/soak-<n>.json)')
    args = parser.parse_args()
    formation = (ROOT / args.formation).resolve()
    ids = [v['id'] for v in yaml.safe_load(formation.read_text())['vessels']]
    out = Path(args.out) if args.out else ROOT / 'output' / f'soak-{len(ids)}.json'
    lease_ros_domain(f'soak_{len(ids)}')
    goal = far_goal(formation)
    result = {'formation': formation.stem, 'vessels': len(ids), 'samples': args.samples,
              'every': args.every, 'warmup': args.warmup, 'goal': goal,
              'lockstep_timeout': args.lockstep_timeout, 'controller': 'ddpg',
              'machine': {'cpus': os.cpu_count(), 'platform': platform.platform(),
                          'python': sys.version.split()[0],
                          'load_average_start': os.getloadavg(),
                          'reference_cpu_ms_start': reference_cpu_ms()},
              'records': []}
    monitor = Monitor()
    # After rclpy.init, whose handlers would shut the monitor's context down under its spin:
    # a signal ends the run between records, and the JSON and the curve are still written.
    stop = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda received, _frame: stop.append(received))
    run = Run(ROOT / 'output' / f'soak_logs-{len(ids)}')
    started = time.monotonic()
    try:
        sim, manager = start_simulator_and_manager(
            run, monitor, formation, f'goal:=[{goal[0]!r},{goal[1]!r}]', 'mode:=lockstep',
            f'max_steps:={args.samples}', f'lockstep_timeout:={args.lockstep_timeout}')
        fleet = run.start('usv_policy', 'fleet', '--ros-args', '-p', f'formation:={formation}',
                          '-p', 'controller:=ddpg')
        processes = dict(zip(PROCESSES, (sim, manager, fleet)))
        next_record = 0
        while not stop:
            if args.wall_limit and time.monotonic() - started > args.wall_limit:
                result['stopped'] = f'wall limit of {args.wall_limit} s'
                break
            dead = [name for name, p in processes.items() if p.poll() is not None]
            if dead:
                result['stopped'] = f'{dead} exited (logs in {run.logs})'
                break
            # The monitor keeps the wall time of every step it saw; only the newest matters.
            monitor.seen.clear()
            monitor.executor.spin_once(timeout_sec=0.5)
            status = monitor.status
            if status.step >= next_record or status.done:
                result['records'].append(record(status.step, started, processes, status))
                print(json.dumps(result['records'][-1]), flush=True)
                next_record = (status.step // args.every + 1) * args.every
                result['summary'] = summary(result['records'], args.warmup)
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_text(json.dumps(result, indent=1) + '\n')
            if status.done:
                result['stopped'] = f'done ({status.reason}) at sample {status.step}'
                break
        else:
            result['stopped'] = f'signal {stop[0]}'
    finally:
        run.stop()
    result['machine']['load_average_end'] = os.getloadavg()
    result['wall_s'] = round(time.monotonic() - started, 1)
    result['summary'] = summary(result['records'], args.warmup)
    out.write_text(json.dumps(result, indent=1) + '\n')
    if result['records']:
        plot(result, out.with_suffix('.png'))
    print(json.dumps({k: result[k] for k in ('stopped', 'wall_s', 'summary')}, indent=1))
    print(f'wrote {out} and {out.with_suffix(".png")}')
    monitor.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
