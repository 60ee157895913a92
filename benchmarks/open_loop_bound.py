"""Open-loop bound: how close to the bar can any follower controller come on a run.

For each formation and goal the leader runs its actor, as in the evaluator, so its path is
the evaluator's. Every follower's acceleration and turn rate at every sample become free
variables. They start from the followers' actors' actions and are optimised by Adam through
the torch eq. (1) of chain tuning on the bar's score (objective ``'bar'``: each follower's
mean distance and angle errors over the second half of the run, in units of 1 m and 2 deg).
Both runs are scored by the core's :func:`usv_formation.metrics.summarize_run`.

The optimised actions know the leader's whole path in advance, which no causal controller
does, and gradient descent finds a local optimum. So the result is an achievable point, not
a proof of the best one: a follower that the bound puts inside the bar and the actors leave
outside is missed by the controller, not by the physics (speed, acceleration and turn-rate
limits). The objective has no separation term; both runs' closest approach of two vessels
is reported beside the errors. Usage::

    python benchmarks/open_loop_bound.py --formation params/formations/diamond8.yaml
        --goal 480,300 [--goal X,Y ...] [--models models] [--iterations 3000]
        [--json output/open_loop_bound.json]

(one command line).
"""

import argparse
import json
import os
import platform
import sys
import time

import torch
from usv_formation import kinematics, mdp, metrics
from usv_formation.formation import load_formation
from usv_policy import chain_tuning
from usv_policy.actor import load_actor
from usv_policy.evaluate import parse_goal

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GOAL_TOLERANCE = 5.0
STEP_LIMIT = 300


class OpenLoopRollout(chain_tuning.ChainRollout):
    """A :class:`ChainRollout` whose followers replay ``accel`` and ``turn_rate`` ``(S, F)``."""

    def __init__(self, formation, limits, leader, layout, accel, turn_rate):
        super().__init__(formation, limits, leader, {}, layout, torch.float64)
        # Replayed actions need no plans of the vessels ahead.
        self.followed_plan_horizon = 0
        self.accel = accel
        self.turn_rate = turn_rate
        self.sample = 0

    def run(self, state, distance, angle, goal, steps, goal_tolerance):
        """Replay from the first sample; see :meth:`ChainRollout.run`."""
        self.sample = 0
        return super().run(state, distance, angle, goal, steps, goal_tolerance)

    def actions(self, state, previous, distance, angle, goal, leader_plan=None,
                followed_own_plan=None):
        """Return the leader actor's action and the followers' next free actions."""
        sample, self.sample = self.sample, self.sample + 1
        return self.with_leader(state, goal, self.accel[sample][None],
                                self.turn_rate[sample][None], leader_plan)


def load_models(models, limits):
    """Return ``(layout, leader, followers)``: the actor set in ``models``, validated."""
    layout = chain_tuning.model_follower_layout(models)
    leader = load_actor(models, 'leader', layout, limits).module
    followers = {role: load_actor(models, role, layout, limits).module
                 for role in chain_tuning.FOLLOWER_ROLES}
    return layout, leader, followers


def plan_methods(followers, layout):
    """Return the followers' own-plan predictors for a layout that observes them, or None."""
    if not mdp.follower_layout(layout).followed_plan_horizon:
        return None
    return {role: module.plan for role, module in followers.items()}


def scored(formation, states, goal, limits):
    """Return the core's scores of one run, ``({follower id: [d err m, angle err deg]}, sep)``.

    The errors are the mean absolute ones of the run's second half; ``sep`` is its closest
    approach of two vessels (m).
    """
    summary = metrics.summarize_run(formation, states, goal, limits, GOAL_TOLERANCE)
    return ({vid: [f['mean_abs_distance_error_m'], f['mean_abs_angle_error_deg']]
             for vid, f in summary['followers'].items()}, summary['min_separation_m'])


def bound(formation, goal, limits, models, iterations, lr):
    """Optimise one run's follower actions; return the actors' and the bound's scores.

    ``models`` is :func:`load_models`' triple.
    """
    layout, leader, followers = models
    topology = formation.topology()
    start = torch.as_tensor(formation.initial_state())[None]
    distance = torch.as_tensor(topology.distance[1:])[None]
    angle = torch.as_tensor(topology.angle[1:])[None]
    target = torch.tensor([goal], dtype=torch.float64)
    actors = chain_tuning.ChainRollout(formation, limits, leader, followers, layout,
                                       torch.float64, predictors=plan_methods(followers, layout))
    with torch.no_grad():
        states, active = actors.run(start, distance, angle, target, STEP_LIMIT, GOAL_TOLERANCE)
        samples = int(active[:, 0].sum())
        states = states[:samples]
        accel, turn_rate = zip(*actors.commands[:samples - 1])
    accel = torch.cat(accel)[:, 1:].clone().requires_grad_(True)
    turn_rate = torch.cat(turn_rate)[:, 1:].clone().requires_grad_(True)
    rollout = OpenLoopRollout(formation, limits, leader, layout, accel, turn_rate)
    config = chain_tuning.ChainTuningConfig(objective='bar')
    optimizer = torch.optim.Adam([accel, turn_rate], lr=lr)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, iterations)
    accel_max, turn_rate_max = rollout.bounds.accel_max[1:], rollout.bounds.turn_rate_max[1:]
    losses, best = [], (float('inf'), None)
    for _ in range(iterations):
        run_states, run_active = rollout.run(start, distance, angle, target, samples - 1,
                                             GOAL_TOLERANCE)
        loss = chain_tuning.chain_loss(*rollout.errors(run_states, distance, angle),
                                       run_active, config)
        losses.append(float(loss.detach()))
        if losses[-1] < best[0]:
            # Adam's first steps can raise the loss; the bound is the best point visited,
            # so it is never worse than the actors' own actions (the first point).
            best = (losses[-1], (accel.detach().clone(), turn_rate.detach().clone()))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        schedule.step()
        with torch.no_grad():
            # Eq. (1) clips the actions; keeping them in bounds keeps their gradient alive.
            accel.copy_(torch.maximum(torch.minimum(accel, accel_max), -accel_max))
            turn_rate.copy_(torch.maximum(torch.minimum(turn_rate, turn_rate_max),
                                          -turn_rate_max))
    with torch.no_grad():
        rollout.accel, rollout.turn_rate = best[1]
        final, _ = rollout.run(start, distance, angle, target, samples - 1, GOAL_TOLERANCE)
    actors_errors, actors_separation = scored(formation, states[:, 0].numpy(), goal, limits)
    bound_errors, bound_separation = scored(formation, final[:, 0].numpy(), goal, limits)
    return {'steps': samples - 1, 'actors': actors_errors, 'open_loop': bound_errors,
            'actors_min_separation_m': actors_separation,
            'open_loop_min_separation_m': bound_separation,
            'actors_loss': losses[0], 'open_loop_loss': best[0]}


def main(argv=None):
    """Bound every formation x goal, print one line per follower and write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--formation', action='append', required=True, help='formation YAML')
    parser.add_argument('--goal', action='append', type=parse_goal, required=True,
                        help='leader goal X,Y (m), repeatable')
    parser.add_argument('--models', default=os.path.join(_ROOT, 'models'))
    parser.add_argument('--vessels', default=os.path.join(_ROOT, 'params', 'vessels.yaml'))
    parser.add_argument('--iterations', type=int, default=3000)
    parser.add_argument('--lr', type=float, default=3e-3, help='Adam step (m/s^2 and rad/s)')
    parser.add_argument('--json', default=os.path.join('output', 'open_loop_bound.json'))
    args = parser.parse_args(argv)
    if args.iterations < 1 or not args.lr > 0.0:
        parser.error('--iterations must be >= 1 and --lr > 0')
    torch.manual_seed(0)
    torch.set_num_threads(1)
    try:
        # Every file is read before the first run, so a bad one costs no compute.
        limits = kinematics.VesselLimits.from_yaml(args.vessels)
        formations = [load_formation(path) for path in args.formation]
        models = load_models(args.models, limits)
    except (OSError, ValueError) as error:
        print(f'open_loop_bound: error: {error}', file=sys.stderr)
        return 2
    started = time.time()
    runs = []
    for formation in formations:
        for goal in args.goal:
            result = bound(formation, goal, limits, models, args.iterations, args.lr)
            runs.append({'formation': formation.name, 'goal': list(goal), **result})
            for vid, actor in result['actors'].items():
                best = result['open_loop'][vid]
                print(f'{formation.name} {goal[0]:g},{goal[1]:g} {vid}: actors '
                      f'{actor[0]:.2f} m {actor[1]:.2f} deg, open loop {best[0]:.2f} m '
                      f'{best[1]:.2f} deg', flush=True)
            print(f'{formation.name} {goal[0]:g},{goal[1]:g} closest approach: actors '
                  f'{result["actors_min_separation_m"]:.1f} m, open loop '
                  f'{result["open_loop_min_separation_m"]:.1f} m', flush=True)
    counts = {key: sum(metrics.inside_bar(*run[key][vid]) for run in runs for vid in run[key])
              for key in ('actors', 'open_loop')}
    total = sum(len(run['actors']) for run in runs)
    print(f'inside 1 m and 2 deg: actors {counts["actors"]}/{total}, open loop '
          f'{counts["open_loop"]}/{total}')
    report = {'runs': runs, 'inside': counts, 'followers': total, 'models': args.models,
              'iterations': args.iterations, 'lr': args.lr,
              'wall_time_s': round(time.time() - started, 1),
              'machine': {'platform': platform.platform(), 'cpus': os.cpu_count(),
                          'torch': torch.__version__}}
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, 'w', encoding='utf-8') as stream:
        json.dump(report, stream, indent=1)
    print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
