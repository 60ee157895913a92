"""CPU cost of the policy's inference: per vessel, and per fleet-host step (a script).

::

    source activate.sh
    python benchmarks/inference_cost.py                       # this checkout
    python benchmarks/inference_cost.py --baseline /work/main # and another one, same run

Writes output/inference_cost.json. Each checkout's ``ros_ws/src`` core and usv_policy run
in their own subprocess (no ROS), one after the other, on the shipped models:

1. ``per_vessel_us``: one ``rollout.vessel_command`` of each role (observation and actor
   call; a follower's with its plan prediction, a leader's with its ease-out and turning
   circle rules), as a policy node computes it at a sample.
2. ``fleet_step_ms``: the inference of one step of a binary-tree fleet of N vessels (vessel
   i follows (i - 1) // 2, the trees of benchmarks/bench_graph.py) as the fleet host
   computes it: the leader's command and plan step, then every follower's command, one
   ``vessel_command`` each (a checkout without ``rollout.follower_actions``) or one
   ``follower_actions`` call per role on the stacked inputs (the batching fleet host).

Times are thread CPU time (``time.thread_time``), the best of 5 repeats, so that other
processes on a shared machine cost less than in wall time; with ``--rounds N`` the checkouts
are measured in turn N times and each figure is the best of its rounds, so that a change in
the machine's load in the middle of the run weighs on both alike. The load average is
recorded.
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parent.parent
SIZES = (3, 6, 12, 24, 48, 100)


def best_cpu_us(call, count, repeats=5):
    """Best thread CPU time of ``call()`` over ``repeats`` runs of ``count``, in us."""
    for _ in range(max(count // 10, 5)):
        call()
    best = float('inf')
    for _ in range(repeats):
        started = time.thread_time()
        for _ in range(count):
            call()
        best = min(best, (time.thread_time() - started) / count * 1e6)
    return best


def measure(src):
    """Measurements of the core and usv_policy under ``src`` (a checkout's ros_ws/src)."""
    for package in ('usv_policy', 'usv_formation'):
        sys.path.insert(0, str(Path(src) / package))
    import numpy as np
    from usv_formation import kinematics, mdp
    from usv_policy import rollout
    from usv_policy.actor import load_actors
    from usv_policy.evaluate import model_follower_layout

    models = str(ROOT / 'models')
    layout = model_follower_layout(models)
    limits = kinematics.VesselLimits.from_yaml(ROOT / 'params' / 'vessels.yaml')
    actors = load_actors(models, layout, limits)
    planning = mdp.follower_layout(layout).followed_plan_horizon > 0
    turns = mdp.follower_layout(layout).plan_horizon
    goal = (250.0, 1000.0)
    rng = np.random.default_rng(0)

    def follower(role, own, followed, window, own_plan):
        return rollout.vessel_command(
            actors[role], role, own, followed, slot=(30.0, 2.618), limits=limits,
            follower_layout=layout, leader_plan=window if turns else None,
            followed_own_plan=window[:mdp.PLAN_HORIZON] if planning else None,
            own_plan=own_plan)

    window = rng.uniform(-0.07, 0.07, max(turns, mdp.PLAN_HORIZON))
    own = np.array([220.0, 220.0, 5.0, 1.5])
    followed = np.array([250.0, 250.0, 5.1, 1.57])
    per_vessel = {'leader': best_cpu_us(lambda: rollout.vessel_command(
        actors['leader'], 'leader', own, goal=goal, limits=limits), 2000)}
    for role in ('left', 'right'):
        per_vessel[role] = best_cpu_us(
            lambda: follower(role, own, followed, window, [] if planning else None), 2000)

    batched = hasattr(rollout, 'follower_actions')
    law = rollout.leader_law(actors['leader'], goal, limits)
    fleet = {}
    for size in SIZES:
        states = np.column_stack([rng.uniform(0, 500, (size, 2)), rng.uniform(4, 6, size),
                                  rng.uniform(1.4, 1.7, size)])
        roles = ['leader'] + ['left' if i % 2 else 'right' for i in range(1, size)]
        by_role = {role: [i for i in range(1, size) if roles[i] == role]
                   for role in ('left', 'right')}

        def step():
            rollout.vessel_command(actors['leader'], 'leader', states[0], goal=goal,
                                   limits=limits)
            # The leader's plan: mdp.LeaderPlanner rolls one new step a sample.
            mdp.roll_leader(law, states[0], limits, 1)
            if not batched:
                for i in range(1, size):
                    follower(roles[i], states[i], states[(i - 1) // 2], window,
                             [] if planning else None)
                return
            for role, rows in by_role.items():
                if rows:
                    rollout.follower_actions(
                        actors[role], role, np.array([states[i] for i in rows]),
                        np.array([states[(i - 1) // 2] for i in rows]),
                        np.array([30.0] * len(rows)), np.array([2.618] * len(rows)), limits,
                        layout, np.array([window[:turns]] * len(rows)) if turns else None,
                        np.array([window[:mdp.PLAN_HORIZON]] * len(rows)) if planning
                        else None, planning)
        fleet[size] = round(best_cpu_us(step, max(2000 // size, 10)) / 1000.0, 3)
    return {'src': str(src), 'batched_fleet': batched,
            'per_vessel_us': {role: round(us, 1) for role, us in per_vessel.items()},
            'fleet_step_ms': fleet}


def run_checkout(checkout):
    """Measure ``checkout``'s code in a subprocess of this script; return its JSON."""
    src = Path(checkout) / 'ros_ws' / 'src'
    out = subprocess.run([sys.executable, __file__, '--measure', str(src)], check=True,
                         capture_output=True, text=True, cwd=ROOT)
    return json.loads(out.stdout.splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--baseline', help='another checkout to measure in the same run')
    parser.add_argument('--rounds', type=int, default=3,
                        help='measure the checkouts in turn this many times; keep the best')
    parser.add_argument('--measure', help=argparse.SUPPRESS)
    parser.add_argument('--out', default=str(ROOT / 'output' / 'inference_cost.json'))
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(args.measure)))
        return 0
    result = {'machine': {'cpus': os.cpu_count(), 'load_average_start': os.getloadavg()}}
    checkouts = {'current': ROOT}
    if args.baseline:
        checkouts = {'baseline': Path(args.baseline), **checkouts}
    for _ in range(args.rounds):
        for name, checkout in checkouts.items():
            found = run_checkout(checkout)
            if name in result:
                for table in ('per_vessel_us', 'fleet_step_ms'):
                    result[name][table] = {key: min(value, found[table][key])
                                           for key, value in result[name][table].items()}
            else:
                result[name] = found
    result['machine']['rounds'] = args.rounds
    result['machine']['load_average_end'] = os.getloadavg()
    if args.baseline:
        old, new = result['baseline'], result['current']
        result['ratio_old_over_new'] = {
            'per_vessel': {role: round(old['per_vessel_us'][role] / us, 2)
                           for role, us in new['per_vessel_us'].items()},
            'fleet_step': {size: round(old['fleet_step_ms'][size] / ms, 2)
                           for size, ms in new['fleet_step_ms'].items()}}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + '\n')
    print(json.dumps(result, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
