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
is reported beside the errors.

With ``--rank-by-rank`` the followers are optimised one rank at a time, each rank for its
own score with the ranks ahead fixed (:func:`bound`): a follower that the joint bound puts
inside and this one leaves outside needs the vessels ahead to give up some of their own
score for it. With ``--only-ranks R[,R ...]`` only the followers of those ranks are
optimised, every other vessel replaying the actors' commands: a follower that this bound
puts inside and the actors leave outside is held back by its own actor, not by the vessels
ahead as the actors drive them (the ranks behind it, still replaying, are no longer scored
meaningfully). With ``--window-start N`` every follower's mean errors are taken from sample
``N`` to the end of the run instead of over its second half (still squared as the bar's): an
objective blind to where the bar's half starts, as every follower is (none sees the goal),
scored by the bar all the same. Usage::

    python benchmarks/open_loop_bound.py --formation params/formations/diamond8.yaml
        --goal 480,300 [--goal X,Y ...] [--models models] [--iterations 3000]
        [--rank-by-rank | --only-ranks R[,R ...]] [--window-start N]
        [--json output/open_loop_bound.json]

(one command line).
"""

import argparse
import os
import sys
import time

import torch
from torch_report import write_report
from usv_formation import kinematics, mdp, metrics
from usv_formation.formation import load_formation
from usv_policy import chain_tuning
from usv_policy.actor import load_actor
from usv_policy.evaluate import parse_goal

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GOAL_TOLERANCE = 5.0
STEP_LIMIT = 300


class OpenLoopRollout(chain_tuning.ChainRollout):
    """A :class:`ChainRollout` whose followers replay ``accel`` and ``turn_rate`` ``(S, F)``.

    ``leader`` is the loaded leader :class:`usv_policy.actor.Actor` (:func:`load_models`).
    """

    def __init__(self, formation, limits, leader, layout, accel, turn_rate):
        super().__init__(formation, limits, leader.module, {}, layout, torch.float64,
                         leader_ease_out_s=leader.ease_out_s)
        # Replayed actions need no plans of the vessels ahead.
        self.followed_plan_horizon = 0
        self.accel = accel
        self.turn_rate = turn_rate
        self.sample = 0
        self.leader_plan_cache = None

    def run(self, state, distance, angle, goal, steps, goal_tolerance):
        """Replay from the first sample; see :meth:`ChainRollout.run`."""
        self.sample = 0
        return super().run(state, distance, angle, goal, steps, goal_tolerance)

    def leader_plans(self, leader, goal, samples):
        """Return the leader's plans of :meth:`ChainRollout.leader_plans`, rolled out once.

        The leader ignores its followers, so every replay from the same start and goal
        gives it the same path.
        """
        if self.leader_plan_cache is None or self.leader_plan_cache.shape[1] < samples:
            self.leader_plan_cache = super().leader_plans(leader, goal, samples)
        return self.leader_plan_cache[:, :samples]

    def actions(self, state, previous, distance, angle, goal, leader_plan=None,
                followed_own_plan=None):
        """Return the leader actor's action and the followers' next free actions."""
        sample, self.sample = self.sample, self.sample + 1
        return self.with_leader(state, goal, self.accel[sample][None],
                                self.turn_rate[sample][None], leader_plan)


def load_models(models, limits):
    """Return ``(layout, leader, followers)``: the actor set in ``models``, validated.

    The leader is the loaded :class:`usv_policy.actor.Actor` (its law's ease-out time is in
    its file), the followers are the TorchScript modules.
    """
    layout = chain_tuning.model_follower_layout(models)
    leader = load_actor(models, 'leader', layout, limits)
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


def actors_run(formation, goal, limits, models):
    """Run the actors once; return the replaying rollout of their actions and the run.

    Returns ``(rollout, run_args, states)``: an :class:`OpenLoopRollout` whose free actions
    (``requires_grad``) start as the followers' actors' commands, the arguments of its
    ``run`` that replay them, and the actors' states ``(S + 1, 1, N, 4)``. ``models`` is
    :func:`load_models`' triple.
    """
    layout, leader, followers = models
    topology = formation.topology()
    start = torch.as_tensor(formation.initial_state())[None]
    distance = torch.as_tensor(topology.distance[1:])[None]
    angle = torch.as_tensor(topology.angle[1:])[None]
    target = torch.tensor([goal], dtype=torch.float64)
    actors = chain_tuning.ChainRollout(formation, limits, leader.module, followers, layout,
                                       torch.float64, predictors=plan_methods(followers, layout),
                                       leader_ease_out_s=leader.ease_out_s)
    with torch.no_grad():
        states, active = actors.run(start, distance, angle, target, STEP_LIMIT, GOAL_TOLERANCE)
        samples = int(active[:, 0].sum())
        accel, turn_rate = zip(*actors.commands[:samples - 1])
    accel = torch.cat(accel)[:, 1:].clone().requires_grad_(True)
    turn_rate = torch.cat(turn_rate)[:, 1:].clone().requires_grad_(True)
    rollout = OpenLoopRollout(formation, limits, leader, layout, accel, turn_rate)
    clip_to_bounds(rollout)
    return rollout, (start, distance, angle, target, samples - 1), states[:samples]


def bound(formation, goal, limits, models, iterations, lr, rank_by_rank=False,
          window_start=None, only_ranks=None):
    """Optimise one run's follower actions; return the actors' and the bound's scores.

    ``models`` is :func:`load_models`' triple. With ``rank_by_rank`` the followers of rank
    1 are optimised first, for their own score, then those of rank 2 behind them with rank
    1's actions fixed, and so on: no vessel gives anything up for the ranks behind it, as a
    controller that serves its own score and knows nothing of the vessels behind it would
    not (each follower's policy node sees only itself and the vessel it follows).
    With ``only_ranks`` (ranks, in place of ``rank_by_rank``) only the followers of those
    ranks are optimised, together, every other vessel replaying the actors' commands.
    ``window_start``: see :func:`group_loss`; the scores returned are the bar's either way.
    """
    rollout, run_args, states = actors_run(formation, goal, limits, models)
    config = chain_tuning.ChainTuningConfig(objective='bar')
    ranks = follower_ranks(formation.topology())
    every = torch.ones(len(ranks), dtype=torch.bool)
    if only_ranks:
        groups = [torch.isin(ranks, torch.tensor(only_ranks))]
    elif rank_by_rank:
        groups = [ranks == rank for rank in range(1, int(ranks.max()) + 1)]
    else:
        groups = [every]
    with torch.no_grad():
        actors_loss = group_loss(rollout, run_args, config, every, window_start)
    for group in groups:
        descend(rollout, run_args, config, group, iterations, lr, window_start)
    with torch.no_grad():
        open_loop_loss = group_loss(rollout, run_args, config, every, window_start)
        final, _ = rollout.run(*run_args, GOAL_TOLERANCE)
    actors_errors, actors_separation = scored(formation, states[:, 0].numpy(), goal, limits)
    bound_errors, bound_separation = scored(formation, final[:, 0].numpy(), goal, limits)
    return {'steps': run_args[-1], 'actors': actors_errors, 'open_loop': bound_errors,
            'actors_min_separation_m': actors_separation,
            'open_loop_min_separation_m': bound_separation,
            'actors_loss': float(actors_loss), 'open_loop_loss': float(open_loop_loss)}


def follower_ranks(topology):
    """Each follower's rank, ``(F,)``: 1 behind the leader, 2 behind a rank-1 vessel, ..."""
    rank = [0] * len(topology.followed)
    for vessel in range(1, len(rank)):
        ahead, depth = vessel, 0
        while not topology.is_leader[ahead]:
            ahead, depth = topology.followed[ahead], depth + 1
        rank[vessel] = depth
    return torch.tensor(rank[1:])


def parse_ranks(text):
    """Parse ``--only-ranks``: comma-separated follower ranks, each >= 1."""
    try:
        ranks = sorted({int(rank) for rank in text.split(',')})
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a list of ranks: {text!r}') from None
    if ranks[0] < 1:
        raise argparse.ArgumentTypeError(f'ranks start at 1 (behind the leader): {text!r}')
    return ranks


def check_ranks(formation, only_ranks):
    """Raise ``ValueError`` if ``formation`` has no follower of the ranks ``only_ranks``."""
    if only_ranks is None:
        return
    deepest = int(follower_ranks(formation.topology()).max())
    if only_ranks[0] > deepest:
        raise ValueError(f'{formation.name}: no follower of rank {only_ranks[0]}; its deepest '
                         f'rank is {deepest}')


def clip_to_bounds(rollout):
    """Clip the rollout's free actions to the followers' bounds, in place.

    Eq. (1) clips them anyway; kept in bounds, their gradient stays alive.
    """
    accel_max, turn_rate_max = rollout.bounds.accel_max[1:], rollout.bounds.turn_rate_max[1:]
    with torch.no_grad():
        rollout.accel.copy_(torch.maximum(torch.minimum(rollout.accel, accel_max), -accel_max))
        rollout.turn_rate.copy_(torch.maximum(torch.minimum(rollout.turn_rate, turn_rate_max),
                                              -turn_rate_max))


def group_loss(rollout, run_args, config, group, window_start=None):
    """Return the bar's score of the followers in ``group`` (a mask) on the rollout's actions.

    With ``window_start`` (a sample) each follower's mean errors are taken from it on, not
    over the run's second half.
    """
    states, active = rollout.run(*run_args, GOAL_TOLERANCE)
    distance_error, angle_error = rollout.errors(states, run_args[1], run_args[2])
    return chain_tuning.chain_loss(distance_error[..., group], angle_error[..., group],
                                   active, config, window_start=window_start)


def descend(rollout, run_args, config, group, iterations, lr, window_start=None):
    """Adam on the actions of the followers in ``group`` (a mask) for their score alone.

    The other followers' actions stay as they are. The best point visited is left in the
    rollout's actions: Adam's first steps can raise the loss, so the result is never worse
    than the start. ``window_start``: see :func:`group_loss`.
    """
    accel, turn_rate = rollout.accel, rollout.turn_rate
    optimizer = torch.optim.Adam([accel, turn_rate], lr=lr)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, iterations)
    best = (float('inf'), None)
    for _ in range(iterations):
        loss = group_loss(rollout, run_args, config, group, window_start)
        if float(loss.detach()) < best[0]:
            best = (float(loss.detach()), (accel.detach().clone(), turn_rate.detach().clone()))
        optimizer.zero_grad()
        loss.backward()
        # The vessels ahead of the group steer its score too; with their gradient at zero
        # from the first step, Adam's moments and so its steps of their actions stay zero.
        accel.grad[:, ~group] = 0.0
        turn_rate.grad[:, ~group] = 0.0
        optimizer.step()
        schedule.step()
        clip_to_bounds(rollout)
    with torch.no_grad():
        accel.copy_(best[1][0])
        turn_rate.copy_(best[1][1])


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
    plans = parser.add_mutually_exclusive_group()
    plans.add_argument('--rank-by-rank', action='store_true',
                       help='optimise rank 1 for its own score, then rank 2 behind it, ...')
    plans.add_argument('--only-ranks', type=parse_ranks, default=None, metavar='R[,R ...]',
                       help="optimise only these ranks' followers, behind the actors")
    parser.add_argument('--window-start', type=int, default=None, metavar='N',
                        help="optimise each follower's mean errors from sample N on instead "
                        "of over the run's second half (the scores stay the bar's)")
    args = parser.parse_args(argv)
    if args.iterations < 1 or not args.lr > 0.0:
        parser.error('--iterations must be >= 1 and --lr > 0')
    if args.window_start is not None and args.window_start < 0:
        parser.error('--window-start must be >= 0')
    torch.manual_seed(0)
    torch.set_num_threads(1)
    try:
        # Every file is read before the first run, so a bad one costs no compute.
        limits = kinematics.VesselLimits.from_yaml(args.vessels)
        formations = [load_formation(path) for path in args.formation]
        models = load_models(args.models, limits)
        for formation in formations:
            check_ranks(formation, args.only_ranks)
    except (OSError, ValueError) as error:
        print(f'open_loop_bound: error: {error}', file=sys.stderr)
        return 2
    started = time.time()
    runs = []
    for formation in formations:
        for goal in args.goal:
            result = bound(formation, goal, limits, models, args.iterations, args.lr,
                           args.rank_by_rank, args.window_start, args.only_ranks)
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
              'rank_by_rank': args.rank_by_rank, 'only_ranks': args.only_ranks,
              'window_start': args.window_start,
              'wall_time_s': round(time.time() - started, 1)}
    write_report(args.json, report)
    return 0


if __name__ == '__main__':
    sys.exit(main())
