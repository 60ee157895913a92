"""A rogue writer floods one vessel's /<id>/cmd: does the simulator keep stepping.

::

    source activate.sh
    python benchmarks/flood.py                    # writes output/flood.json
    python benchmarks/flood.py --baseline 59afb99 --modes lockstep

case3 with the classical controller, one process per vessel, in lockstep and in realtime
(rate_factor 1). Each run lets the graph reach step 10, then measures a window of
``--flood-s`` wall seconds (10) during which, in the flooded runs, a separate rogue process
publishes ``--rate`` (1000) VesselCommands per second on /usv1/cmd, each stamped with the
newest step of /sim/status and with a plausible action. Per run: steps per second in the
window (from the simulator's /sim/status), the longest wall gap between two steps, the
commands, missing samples, refusals (wrong step; foreign writer) of usv1 and of all vessels
in the window, and what the rogue sent.

Every combination runs with three simulators, all in the same invocation so that the
machine's state is comparable: ``baseline`` (usv_sim as of ``--baseline``, a git revision),
``new`` (usv_sim of this work tree) and ``new_depth10`` (this work tree with the command
reader's history at the writers' KEEP_LAST 10 instead of 10000, to show whether the deeper
history is what keeps the vessel's own commands from being pushed out). Each simulator is a
copy of the package in output/flood_sims/, run with it first on PYTHONPATH. Ratios to the
unflooded run of the same simulator and mode stand beside the absolute figures.
"""

import argparse
import json
import math
import os
from pathlib import Path
import platform
import shutil
import subprocess
import sys
import time

from bench_graph import cpu_ticks
from bench_graph import finish
from bench_graph import Monitor
from bench_graph import reference_cpu_ms
from bench_graph import Run
from bench_graph import steal_share
from bench_graph import wait_started

ROOT = Path(__file__).resolve().parent.parent
SIMS = ROOT / 'output' / 'flood_sims'
CASE3 = 'params/formations/case3.yaml'
IDS = [f'usv{i}' for i in range(6)]
ROGUE_TARGET = 'usv1'
SIM_PACKAGE = 'ros_ws/src/usv_sim/usv_sim'
DEEP_READER = 'COMMAND_READER_QOS = BACKLOG_QOS'
SHALLOW_READER = 'COMMAND_READER_QOS = STATE_QOS'


def prepare_simulators(baseline):
    """Copy each simulator variant's package below SIMS; return {name: PYTHONPATH dir}."""
    if SIMS.exists():
        shutil.rmtree(SIMS)
    variants = {}
    base = SIMS / 'baseline' / 'usv_sim'
    base.mkdir(parents=True)
    listing = subprocess.run(['git', 'ls-tree', '--name-only', f'{baseline}:{SIM_PACKAGE}'],
                             cwd=ROOT, check=True, capture_output=True, text=True).stdout
    for name in listing.split():
        text = subprocess.run(['git', 'show', f'{baseline}:{SIM_PACKAGE}/{name}'], cwd=ROOT,
                              check=True, capture_output=True, text=True).stdout
        (base / name).write_text(text)
    variants['baseline'] = base.parent
    for name in ('new', 'new_depth10'):
        target = SIMS / name / 'usv_sim'
        shutil.copytree(ROOT / SIM_PACKAGE, target,
                        ignore=shutil.ignore_patterns('__pycache__'))
        variants[name] = target.parent
    simulator = variants['new_depth10'] / 'usv_sim' / 'simulator.py'
    text = simulator.read_text()
    if DEEP_READER not in text:
        raise RuntimeError(f'{simulator}: no line {DEEP_READER!r} to make shallow')
    simulator.write_text(text.replace(DEEP_READER, SHALLOW_READER))
    return variants


def rogue_main(topic, rate, duration):
    """Run the rogue: ``rate`` commands per second on ``topic`` for ``duration`` s."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy
    from rclpy.qos import QoSProfile
    from rclpy.qos import ReliabilityPolicy
    from usv_formation_msgs.msg import SimStatus
    from usv_formation_msgs.msg import VesselCommand

    rclpy.init()
    node = rclpy.create_node('rogue')
    step = [0]
    node.create_subscription(SimStatus, '/sim/status',
                             lambda msg: step.__setitem__(0, msg.step),
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    publisher = node.create_publisher(VesselCommand, topic, QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + 30.0
    while not publisher.get_subscription_count() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    vessel_id = topic.strip('/').split('/')[0]
    print('flooding', flush=True)
    sent = 0
    start = time.monotonic()
    # Bursts of 10 every 10 ms keep the mean rate without a 1 ms timer Python cannot hold.
    while (now := time.monotonic()) < start + duration:
        due = min(int((now - start) * rate) + 10, int(duration * rate))
        while sent < due:
            publisher.publish(VesselCommand(id=vessel_id, step=step[0], acceleration=0.5,
                                            turn_rate=math.radians(3.0)))
            sent += 1
        executor.spin_once(timeout_sec=0.01)
    elapsed = time.monotonic() - start
    print(json.dumps({'sent': sent, 'seconds': round(elapsed, 3)}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def counters_of(status):
    """``{id: VesselCounters fields}`` of a SimStatus (rejected_writer 0 where unknown)."""
    return {c.id: {'commands': c.commands, 'missing': c.missing,
                   'rejected_step': c.rejected_step,
                   'rejected_writer': getattr(c, 'rejected_writer', 0), 'active': c.active}
            for c in status.vessels}


def delta(after, before):
    """Counter differences per vessel, plus their sum over all vessels as 'all'."""
    keys = ('commands', 'missing', 'rejected_step', 'rejected_writer')
    per = {vid: {k: after[vid][k] - before[vid][k] for k in keys} for vid in after}
    per['all'] = {k: sum(per[vid][k] for vid in after) for k in keys}
    return per


def run_case(monitor, pythonpath, mode, flood, args):
    """One graph run; return its figures."""
    # A status of the previous run's simulator can still be on its way: let it land first.
    deadline = time.monotonic() + 2.0
    monitor.spin_until(lambda: time.monotonic() > deadline, 10.0)
    monitor.reset()
    run = Run()
    env = dict(os.environ, PYTHONPATH=f'{pythonpath}{os.pathsep}'
               f'{os.environ.get("PYTHONPATH", "")}')
    try:
        sim = run.start_command(
            'simulator', [sys.executable, '-c', 'from usv_sim.simulator import main; main()',
                          '--ros-args', '-p', f'formation:={CASE3}',
                          '-p', 'goal:=[250.0,100000.0]', '-p', f'mode:={mode}',
                          '-p', 'max_steps:=1000000', '-p', 'rate_factor:=1.0'], env=env)
        wait_started(sim, 'simulator: mode=')
        monitor.spin_until(lambda: monitor.status is not None, 60.0)
        manager = run.start('usv_manager', 'manager', '--ros-args', '-p',
                            f'formation:={CASE3}')
        wait_started(manager, 'formation manager:')
        for i, vid in enumerate(IDS):
            run.start('usv_policy', 'leader' if i == 0 else 'follower', '--ros-args',
                      '-p', f'vessel_id:={vid}', '-p', 'controller:=classical')
        monitor.spin_until(lambda: monitor.status is not None and monitor.status.step >= 10,
                           600.0)
        rogue = None
        if flood:
            rogue = run.start_command('rogue', [
                sys.executable, __file__, '--rogue', f'/{ROGUE_TARGET}/cmd',
                '--rate', str(args.rate), '--flood-s', str(args.flood_s)])
            # Its writer must have matched the simulator before the window opens; the
            # monitor spins meanwhile, so that its status is the current one.
            monitor.spin_until(lambda: 'flooding' in rogue.log.read_text(errors='replace'),
                               60.0)
        before_status = monitor.status
        start_step, start_time = before_status.step, time.monotonic()
        monitor.spin_until(lambda: time.monotonic() - start_time >= args.flood_s,
                           args.flood_s + 60.0)
        after_status = monitor.status
        seen = sorted((k, t) for k, t in monitor.seen.items()
                      if k >= start_step and t >= start_time)
        gaps = [b[1] - a[1] for a, b in zip(seen, seen[1:])]
        entry = {
            'steps': after_status.step - start_step,
            'steps_per_s': round((after_status.step - start_step) / args.flood_s, 2),
            'max_step_gap_s': round(max(gaps), 3) if gaps else None,
            # Where the longest gaps were: (step before it, wall s into the window, gap s).
            'longest_gaps': [(seen[i][0], round(seen[i][1] - start_time, 3), round(gap, 3))
                             for i, gap in sorted(enumerate(gaps), key=lambda g: -g[1])[:3]],
            'counters': delta(counters_of(after_status), counters_of(before_status)),
        }
        if rogue is not None:
            rogue.wait(args.flood_s + 60.0)
            lines = [line for line in rogue.log.read_text().splitlines()
                     if line.startswith('{')]
            entry['rogue'] = json.loads(lines[-1]) if lines else None
        return entry
    finally:
        run.stop()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--baseline', default='',
                        help='git revision whose usv_sim is the baseline (default: where '
                        'this branch left main, so that the rest of the graph matches it)')
    parser.add_argument('--modes', default='lockstep,realtime')
    parser.add_argument('--variants', default='baseline,new,new_depth10')
    parser.add_argument('--rate', type=float, default=1000.0, help='rogue commands per s')
    parser.add_argument('--flood-s', type=float, default=10.0, help='flood and window (s)')
    parser.add_argument('--rogue', default='', help=argparse.SUPPRESS)
    parser.add_argument('--out', default=str(ROOT / 'output' / 'flood.json'))
    args = parser.parse_args()
    if args.rogue:
        return rogue_main(args.rogue, args.rate, args.flood_s)
    if 'ROS_DOMAIN_ID' not in os.environ:
        from usv_tools.domain_lease import lease_domain

        lease = lease_domain('flood')  # held until this process exits
        os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if not args.baseline:
        args.baseline = subprocess.run(['git', 'merge-base', 'HEAD', 'main'], cwd=ROOT,
                                       check=True, capture_output=True,
                                       text=True).stdout.strip()
    variants = prepare_simulators(args.baseline)
    monitor = Monitor()
    result = {'machine': {'cpus': os.cpu_count(), 'platform': platform.platform(),
                          'load_average_start': os.getloadavg()},
              'baseline': args.baseline, 'rate': args.rate, 'flood_s': args.flood_s,
              'runs': []}
    for mode in args.modes.split(','):
        for name in args.variants.split(','):
            quiet = None
            for flood in (False, True):
                reference, ticks = reference_cpu_ms(), cpu_ticks()
                entry = {'mode': mode, 'simulator': name, 'flood': flood,
                         **run_case(monitor, variants[name], mode, flood, args),
                         'reference_cpu_ms': reference, 'steal_share': steal_share(ticks)}
                if quiet is None:
                    quiet = entry
                else:
                    entry['steps_per_s_ratio'] = round(
                        entry['steps_per_s'] / max(quiet['steps_per_s'], 1e-9), 3)
                result['runs'].append(entry)
                print(json.dumps(entry), flush=True)
    return finish(monitor, result, args.out)


if __name__ == '__main__':
    sys.exit(main())
