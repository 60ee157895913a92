"""Known plans: the formation sets with every follower fed what the vessel ahead will do.

Behind a follower, a follower whose models observe the followed vessel's plan (layout
``relative_plan_slot_followed_plan``) is fed that vessel's prediction of its own coming turn
commands (:class:`usv_policy.actor.PlanPredictor`). This script measures what exact
predictions would be worth. It runs each formation and goal of a set as the evaluator does,
then again with every follower fed, at every sample, the turn commands that the vessel it
follows sent at that sample and the next ones in the previous run (the last one held past
the run's end), and repeats that until the commands no longer change (the fixed point, where
each follower is fed what the vessel ahead then does) or ``--passes`` runs are made. Per set
it prints and writes the followers inside the bar with the predictions and with the known
plans, every follower on one side of the bar with one and on the other with the other, and
the largest change of a command in each run's last pass (0 at the fixed point). Usage::

    python benchmarks/known_plans.py [--set NAME ...] [--models models] [--passes 6]
        [--json output/known_plans.json]

(one command line; without ``--set`` every set but ``corner``).
"""

import argparse
import json
import os
import sys

from formation_sets import formation_paths, SETS
import numpy as np
from usv_formation import kinematics, mdp, metrics
from usv_formation.formation import load_formation
from usv_policy.evaluate import model_follower_layout
from usv_policy.rollout import DdpgController, run_formation

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STEP_LIMIT = 300


def known_window(commands, step, vessel, horizon):
    """Return the ``horizon`` turn commands of ``vessel`` from ``step`` on, the last held.

    ``commands`` is ``(S, N)``: every vessel's turn command (rad/s) at each sample of a run.
    """
    later = commands[step:step + horizon, vessel]
    held = np.full(horizon - len(later), commands[-1, vessel])
    return np.concatenate([later, held])


class KnownPlanController(DdpgController):
    """A :class:`usv_policy.rollout.DdpgController` that records the turn commands it sends.

    With ``commands`` (``(S, N)``, a previous run's record) every follower observes the
    followed vessel's commands of that run (:func:`known_window`) in place of its prediction.
    """

    def __init__(self, formation, limits, models_dir, follower_layout, commands=None):
        super().__init__(formation, limits, models_dir, follower_layout)
        self.commands = commands
        self.sent = []

    def act(self, state, goal, previous=None):
        """As :meth:`usv_policy.rollout.DdpgController.act`, recording the turn commands."""
        if previous is None:
            self.sent = []
        accel, turn_rate = super().act(state, goal, previous)
        self.sent.append(turn_rate.copy())
        return accel, turn_rate

    def followed_own_plan(self, followed, leader_plan):
        """Return the previous run's commands of vessel ``followed`` from this sample on."""
        if self.commands is None:
            return super().followed_own_plan(followed, leader_plan)
        return known_window(self.commands, len(self.sent), followed, self.followed_plan_horizon)


def bar_sides(formation, states, goal, limits):
    """Return ``{follower id: (distance error m, angle error deg, inside)}`` of one run."""
    followers = metrics.summarize_run(formation, states, goal, limits)['followers']
    return {vessel: (e['mean_abs_distance_error_m'], e['mean_abs_angle_error_deg'],
                     bool(metrics.inside_bar(e['mean_abs_distance_error_m'],
                                             e['mean_abs_angle_error_deg'])))
            for vessel, e in followers.items()}


def known_plan_controller(formation, limits, models_dir):
    """Return a :class:`KnownPlanController` of the models in ``models_dir``.

    Raises:
        ValueError: the models observe no followed vessel's plan (nothing to feed).
    """
    layout = model_follower_layout(models_dir)
    if not mdp.follower_layout(layout).followed_plan_horizon:
        raise ValueError(f'the models in {models_dir} observe no followed vessel plan '
                         f'(layout {layout!r})')
    return KnownPlanController(formation, limits, models_dir, layout)


def run_with_known_plans(controller, goal, passes):
    """Run the ``controller``'s formation to ``goal`` with the predictions, then with plans.

    The runs with known plans are at most ``passes``, ending at the fixed point. Returns
    ``(predicted, known, change)``: :func:`bar_sides` of the first run and of the last, and
    the largest change (rad/s) of a command between the last two runs (``inf`` where they
    differ in length).
    """
    formation, limits = controller.formation, controller.limits
    controller.commands = None
    states = run_formation(formation, goal, controller, limits, STEP_LIMIT)
    predicted = bar_sides(formation, states, goal, limits)
    change = np.inf
    for _ in range(passes):
        controller.commands = np.array(controller.sent)
        states = run_formation(formation, goal, controller, limits, STEP_LIMIT)
        sent = np.array(controller.sent)
        change = (float(np.abs(sent - controller.commands).max())
                  if sent.shape == controller.commands.shape else np.inf)
        if change == 0.0:
            break
    return predicted, bar_sides(formation, states, goal, limits), change


def score_set(name, limits, models_dir, passes):
    """Return one set's line of the report (see the module docstring)."""
    line = {'followers': 0, 'inside_with_predictions': 0, 'inside_with_known_plans': 0,
            'changed': [], 'largest_last_change_deg_s': 0.0}
    for path in formation_paths(name):
        formation = load_formation(path)
        controller = known_plan_controller(formation, limits, models_dir)
        for goal in SETS[name][1]:
            predicted, known, change = run_with_known_plans(controller, goal, passes)
            line['followers'] += len(known)
            line['inside_with_predictions'] += sum(side[2] for side in predicted.values())
            line['inside_with_known_plans'] += sum(side[2] for side in known.values())
            line['largest_last_change_deg_s'] = max(line['largest_last_change_deg_s'],
                                                    float(np.degrees(change)))
            line['changed'] += [
                {'formation': formation.name, 'goal': [float(goal[0]), float(goal[1])],
                 'follower': vessel, 'predicted': list(predicted[vessel][:2]),
                 'known': list(known[vessel][:2])}
                for vessel in known if known[vessel][2] != predicted[vessel][2]]
    return line


def main(argv=None):
    """Score every chosen set with predicted and with known plans; write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--set', action='append', dest='sets', choices=tuple(SETS),
                        help='a set to score, repeatable (default: every set but corner)')
    parser.add_argument('--models', default=os.path.join(_ROOT, 'models'))
    parser.add_argument('--vessels', default=os.path.join(_ROOT, 'params', 'vessels.yaml'))
    parser.add_argument('--passes', type=int, default=6,
                        help='runs with known plans after the first (default 6)')
    parser.add_argument('--json', default=os.path.join('output', 'known_plans.json'))
    args = parser.parse_args(argv)
    if args.passes < 1:
        parser.error(f'--passes must be at least 1, got {args.passes}')
    names = args.sets or [name for name in SETS if name != 'corner']
    try:
        limits = kinematics.VesselLimits.from_yaml(args.vessels)
        lines = {name: score_set(name, limits, args.models, args.passes) for name in names}
    except (OSError, ValueError) as error:
        print(f'known_plans: error: {error}', file=sys.stderr)
        return 2
    for name, line in lines.items():
        print(f'{name}: {line["inside_with_predictions"]} of {line["followers"]} followers '
              f'inside with the predictions, {line["inside_with_known_plans"]} with known '
              f'plans; largest change in a last pass {line["largest_last_change_deg_s"]:.3g} '
              'deg/s')
        for row in line['changed']:
            print(f'  {row["formation"]} {row["follower"]} -> {row["goal"][0]:g},'
                  f'{row["goal"][1]:g}: {row["predicted"][0]:.2f} m {row["predicted"][1]:.2f} '
                  f'deg predicted, {row["known"][0]:.2f} m {row["known"][1]:.2f} deg known')
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, 'w') as out:
        json.dump({'models': args.models, 'passes': args.passes, 'sets': lines}, out, indent=1)
    print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
