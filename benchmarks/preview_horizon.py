"""Preview horizon: how far ahead a follower must know the vessel it follows to hold its slot.

The formation runs its actors to the goal as in the evaluator. Then one follower at the back
of a chain (no vessel follows it, so nothing else changes) is replaced by a receding-horizon
controller that knows, at every sample, the next ``H`` states of the vessel it follows
exactly, as the actors drove them. At every sample it optimises its next ``H`` accelerations
and turn rates (Adam, ``--iterations`` steps from the last sample's, shifted by one) for the
sum of its squared distance and angle errors over those samples in the bar's units (1 m and
2 deg), applies the first and moves on by eq. (1). It sees neither the goal nor where the
bar's half starts. Both runs are scored by the core's
:func:`usv_formation.metrics.summarize_run`.

A policy node is fed :data:`usv_formation.mdp.PLAN_HORIZON` of the followed vessel's coming
turn commands, its prediction of them. The horizon from which this controller, fed far more
(exact states, not predicted commands), comes inside the bar is a floor on the preview a
follower needs there; where it comes inside at the plan's horizon, the information a node
gets suffices and the actor is what misses. Usage::

    python benchmarks/preview_horizon.py --formation params/formations/vee9.yaml
        --goal 20,200 --follower usv7 [--horizon 10 --horizon 20 ...] [--iterations 60]
        [--models models] [--json output/preview_horizon.json]

(one command line).
"""

import argparse
import math
import os
import sys
import time
import types

import torch
from torch_report import write_report
from usv_formation import kinematics, metrics
from usv_formation.formation import load_formation
from usv_policy import chain_tuning
from usv_policy.evaluate import model_follower_layout, parse_goal
from usv_policy.rollout import DdpgController, run_formation

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GOAL_TOLERANCE = 5.0
STEP_LIMIT = 300
# Adam's step on the unbounded action parameters, whose tanh is the action in units of its
# bound: 0.1 moves a command by up to a tenth of its range per step.
ACTION_LR = 0.1


def back_of_chain(formation, follower):
    """Return the index of ``follower`` in ``formation``; it must be a follower nobody follows.

    Raises:
        ValueError: it is not in the formation, is the leader, or a vessel follows it.
    """
    ids = [vessel.id for vessel in formation.vessels]
    if follower not in ids:
        raise ValueError(f'{formation.name}: no vessel {follower!r}; its vessels: {ids}')
    index = ids.index(follower)
    topology = formation.topology()
    if topology.is_leader[index]:
        raise ValueError(f'{formation.name}: {follower} is the leader, not a follower')
    behind = [ids[n] for n in range(len(ids))
              if not topology.is_leader[n] and topology.followed[n] == index]
    if behind:
        raise ValueError(f'{formation.name}: {", ".join(behind)} follow {follower}; pick a '
                         'vessel at the back of a chain')
    return index


class PreviewFollower:
    """The receding-horizon follower ``index`` of ``formation`` behind a known path.

    ``ahead`` ``(S + 1, 4)``: the states of the vessel it follows at every sample.
    """

    def __init__(self, formation, index, ahead, limits, horizon, iterations):
        topology = formation.topology()
        bounds = kinematics.action_bounds(topology.is_leader, limits)
        self.bounds = types.SimpleNamespace(**{
            name: torch.tensor(float(getattr(bounds, name)[index]), dtype=torch.float64)
            for name in ('accel_max', 'turn_rate_max', 'speed_min', 'speed_max')})
        self.side = float(topology.side[index])
        self.distance = float(topology.distance[index])
        self.angle = float(topology.angle[index])
        self.ahead = torch.as_tensor(ahead, dtype=torch.float64)
        self.sample_time = limits.sample_time
        self.horizon = horizon
        self.iterations = iterations

    def step(self, state, accel_parameter, turn_parameter):
        """Eq. (1) from ``state`` with the actions ``tanh(parameter) * bound``."""
        return chain_tuning.step(state, self.bounds.accel_max * torch.tanh(accel_parameter),
                                 self.bounds.turn_rate_max * torch.tanh(turn_parameter),
                                 self.bounds, self.sample_time)

    def cost(self, state, sample, accel_parameter, turn_parameter):
        """Return the squared errors, in bar units, of the samples after ``sample`` it plans."""
        cost = state.new_zeros(())
        for k in range(len(accel_parameter)):
            state = self.step(state, accel_parameter[k], turn_parameter[k])
            distance_error, angle_error = chain_tuning.follower_errors(
                state, self.ahead[sample + 1 + k], self.side, self.distance, self.angle)
            cost = cost + distance_error ** 2 + (angle_error / math.radians(2.0)) ** 2
        return cost

    def run(self, start):
        """Return its states ``(S + 1, 4)`` from ``start`` over the known path's samples."""
        samples = len(self.ahead) - 1
        state = torch.as_tensor(start, dtype=torch.float64)
        states = [state]
        accel = torch.zeros(self.horizon, dtype=torch.float64)
        turn = torch.zeros(self.horizon, dtype=torch.float64)
        for sample in range(samples):
            # Warm start: the last plan one sample on, its last action held.
            planned = min(self.horizon, samples - sample)
            accel = torch.cat([accel[1:], accel[-1:]])[:planned].requires_grad_(True)
            turn = torch.cat([turn[1:], turn[-1:]])[:planned].requires_grad_(True)
            optimizer = torch.optim.Adam([accel, turn], lr=ACTION_LR)
            for _ in range(self.iterations):
                optimizer.zero_grad()
                self.cost(state, sample, accel, turn).backward()
                optimizer.step()
            accel, turn = accel.detach(), turn.detach()
            with torch.no_grad():
                state = self.step(state, accel[0], turn[0])
            states.append(state)
        return torch.stack(states).numpy()


def scored(formation, states, goal, limits, follower):
    """Return ``[mean |d err| m, mean |angle err| deg]`` of ``follower`` on the bar's half."""
    summary = metrics.summarize_run(formation, states, goal, limits, GOAL_TOLERANCE)
    errors = summary['followers'][follower]
    return [errors['mean_abs_distance_error_m'], errors['mean_abs_angle_error_deg']]


def actors_controller(formation, limits, models):
    """Return the evaluator's controller of ``formation`` with the actor set in ``models``."""
    return DdpgController(formation, limits, models, model_follower_layout(models))


def preview(formation, goal, follower, limits, controller, horizons, iterations):
    """Run the actors (``controller``), then the preview follower at each horizon.

    Returns the run's steps and the follower's scores: the actors' and each horizon's.
    """
    index = back_of_chain(formation, follower)
    states = run_formation(formation, goal, controller, limits, STEP_LIMIT, GOAL_TOLERANCE)
    ahead = states[:, formation.topology().followed[index]]
    result = {'steps': len(states) - 1,
              'actors': scored(formation, states, goal, limits, follower), 'preview': {}}
    for horizon in horizons:
        started = time.time()
        replaced = states.copy()
        replaced[:, index] = PreviewFollower(formation, index, ahead, limits, horizon,
                                             iterations).run(states[0, index])
        result['preview'][str(horizon)] = {
            'errors': scored(formation, replaced, goal, limits, follower),
            'wall_time_s': round(time.time() - started, 1)}
    return result


def main(argv=None):
    """Score the actors and the preview follower at every horizon; print and write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--formation', required=True, help='formation YAML')
    parser.add_argument('--goal', action='append', type=parse_goal, required=True,
                        help='leader goal X,Y (m), repeatable')
    parser.add_argument('--follower', required=True, help='a follower nobody follows')
    parser.add_argument('--horizon', action='append', type=int, default=None,
                        help='samples of preview, repeatable (default 10, 15 and 20)')
    parser.add_argument('--iterations', type=int, default=60, help='Adam steps per sample')
    parser.add_argument('--models', default=os.path.join(_ROOT, 'models'))
    parser.add_argument('--vessels', default=os.path.join(_ROOT, 'params', 'vessels.yaml'))
    parser.add_argument('--json', default=os.path.join('output', 'preview_horizon.json'))
    args = parser.parse_args(argv)
    horizons = args.horizon or [10, 15, 20]
    if min(horizons) < 1 or args.iterations < 1:
        parser.error('--horizon and --iterations must be >= 1')
    torch.manual_seed(0)
    torch.set_num_threads(1)
    try:
        # Every file is read before the first run, so a bad one costs no compute.
        limits = kinematics.VesselLimits.from_yaml(args.vessels)
        formation = load_formation(args.formation)
        back_of_chain(formation, args.follower)
        controller = actors_controller(formation, limits, args.models)
    except (OSError, ValueError) as error:
        print(f'preview_horizon: error: {error}', file=sys.stderr)
        return 2
    runs = []
    for goal in args.goal:
        result = preview(formation, goal, args.follower, limits, controller, horizons,
                         args.iterations)
        runs.append({'formation': formation.name, 'goal': list(goal),
                     'follower': args.follower, **result})
        line = ', '.join(f'H={h} {r["errors"][0]:.2f} m {r["errors"][1]:.2f} deg'
                         for h, r in result['preview'].items())
        print(f'{formation.name} {goal[0]:g},{goal[1]:g} {args.follower}: actors '
              f'{result["actors"][0]:.2f} m {result["actors"][1]:.2f} deg; {line}', flush=True)
    write_report(args.json, {'runs': runs, 'models': args.models,
                             'iterations': args.iterations})
    return 0


if __name__ == '__main__':
    sys.exit(main())
