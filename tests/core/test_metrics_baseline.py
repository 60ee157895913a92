"""Metrics, the shortest-time bound against brute force, the baseline, PettingZoo's API test."""

import math

from _paths import formation_file, VESSELS
import numpy as np
import pytest
from usv_formation import kinematics, metrics
from usv_formation.classical import ClassicalController
from usv_formation.formation import CORNER_GOALS, load_formation

LIMITS = kinematics.VesselLimits.from_yaml(VESSELS)
SPEED = 5.0
TURN = math.radians(4.0)
START = (250.0, 250.0, math.pi / 2)
# Goals outside both turning circles: ahead, the corners, behind, far to one side.
GOALS = [(250.0, 480.0), *CORNER_GOALS, (250.0, 20.0), (480.0, 260.0), (420.0, 330.0)]


def continuous_brute_force(goal, tolerance=5.0, samples=40001):
    """Turn at the limit for tau (fine grid) in either direction, then straight to the disc."""
    x0, y0, phi0 = START
    radius = SPEED / TURN
    best = math.inf
    tau = np.linspace(0.0, 2 * math.pi / TURN, samples)
    for side in (1.0, -1.0):
        heading = phi0 + side * TURN * tau
        x = x0 + side * radius * (np.sin(heading) - math.sin(phi0))
        y = y0 - side * radius * (np.cos(heading) - math.cos(phi0))
        dx, dy = goal[0] - x, goal[1] - y
        along = dx * np.cos(heading) + dy * np.sin(heading)
        across2 = dx ** 2 + dy ** 2 - along ** 2
        reach = along - np.sqrt(np.maximum(tolerance ** 2 - across2, 0.0))
        ok = (across2 <= tolerance ** 2) & (reach >= 0)
        best = min(best, float(np.min(tau[ok] + reach[ok] / SPEED)))
        inside = np.hypot(dx, dy) <= tolerance
        if inside.any():
            best = min(best, float(tau[np.argmax(inside)]))
    return best


def discrete_turn_then_straight(goal, tolerance=5.0, horizon=200):
    """Fewest samples of eq. (1) over every 'k full turn steps + partial + straight' leader."""
    best = math.inf
    for side in (1.0, -1.0):
        for k in range(91):
            for partial in np.linspace(0.0, 1.0, 21):
                rates = np.zeros(horizon)
                rates[:k] = side * TURN
                rates[k] = side * TURN * partial
                heading = START[2] + np.cumsum(rates)
                x = START[0] + np.cumsum(SPEED * np.cos(heading))
                y = START[1] + np.cumsum(SPEED * np.sin(heading))
                hits = np.flatnonzero(np.hypot(goal[0] - x, goal[1] - y) <= tolerance)
                if hits.size:
                    best = min(best, hits[0] + 1)
    return best


@pytest.mark.parametrize('goal', GOALS)
def test_shortest_time_matches_brute_force(goal):
    bound, exact = metrics.shortest_time(*START, goal, SPEED, TURN)
    assert exact
    assert bound == pytest.approx(continuous_brute_force(goal), abs=0.02)
    sampled, exact = metrics.shortest_time(*START, goal, SPEED, TURN, sample_time=1.0)
    assert exact
    # The best sampled turn-then-straight leader needs the sampled bound rounded up to whole
    # samples (0.05 covers the 4 cm by which a chord cuts inside the equivalent circle).
    steps = discrete_turn_then_straight(goal)
    assert sampled - 0.05 <= steps <= sampled + 1.0


def test_random_discrete_leaders_never_beat_bound():
    rng = np.random.default_rng(0)
    goal = (420.0, 330.0)
    bound, _ = metrics.shortest_time(*START, goal, SPEED, TURN, sample_time=1.0)
    rates = TURN * rng.choice([-1.0, 1.0, 0.0], size=(4000, 80), p=[0.1, 0.6, 0.3])
    heading = START[2] + np.cumsum(rates, axis=1)
    x = START[0] + np.cumsum(SPEED * np.cos(heading), axis=1)
    y = START[1] + np.cumsum(SPEED * np.sin(heading), axis=1)
    hit = np.hypot(goal[0] - x, goal[1] - y) <= 5.0
    first = np.where(hit.any(axis=1), hit.argmax(axis=1) + 1, np.inf)
    assert first.min() >= bound - 0.05


def test_inside_turning_circle_falls_back():
    bound, exact = metrics.shortest_time(*START, (270.0, 260.0), SPEED, TURN)
    assert not exact
    assert bound == pytest.approx((math.hypot(20, 10) - 5.0) / SPEED)


def test_settle_step_and_separation():
    distance_error = np.array([9.0, 1.0, 4.0, 1.0, 0.5])
    angle_error = np.zeros(5)
    assert metrics.settle_step(distance_error, angle_error, 30.0) == 3
    assert metrics.settle_step(distance_error[:3], angle_error[:3], 30.0) is None
    states = np.zeros((2, 3, 4))
    states[:, 1, 0] = [10.0, 3.0]
    states[:, 2, 0] = [-7.0, 20.0]
    assert metrics.min_separation(states) == 3.0


def test_the_bar_includes_its_edges_and_excludes_either_error_beyond_them():
    assert metrics.inside_bar(1.0, 2.0)
    assert metrics.inside_bar(0.0, 0.0)
    assert not metrics.inside_bar(1.0 + 1e-9, 0.0)
    assert not metrics.inside_bar(0.0, 2.0 + 1e-9)


def run_baseline(case, goal, steps=200):
    formation = load_formation(formation_file(case))
    bounds = kinematics.action_bounds(formation.topology().is_leader, LIMITS)
    controller = ClassicalController(formation, LIMITS)
    state, previous, states = formation.initial_state(), None, []
    states.append(state)
    for _ in range(steps):
        accel, turn = controller.act(state, goal, previous)
        previous, state = state, kinematics.step(state, accel, turn, bounds, 1.0)
        states.append(state)
        if math.hypot(goal[0] - state[0, 0], goal[1] - state[0, 1]) <= 5.0:
            break
    return formation, metrics.summarize_run(formation, np.array(states), goal, LIMITS)


@pytest.mark.parametrize('case', ['case1', 'case2', 'case3', 'case4'])
@pytest.mark.parametrize('goal', CORNER_GOALS)
def test_classical_baseline_reaches_corner_goals(case, goal):
    formation, summary = run_baseline(case, goal)
    assert set(summary) == {'reached', 'steps', 'leader_time_ratio', 'min_separation_m',
                            'followers'}
    assert summary['reached']
    assert 0.999 < summary['leader_time_ratio'] < 1.05
    assert set(summary['followers']) == {v.id for v in formation.followers}
    for follower in summary['followers'].values():
        assert set(follower) == {'mean_abs_distance_error_m', 'mean_abs_angle_error_deg',
                                 'settle_step'}
        assert follower['mean_abs_distance_error_m'] < 3.0


@pytest.mark.parametrize('layout', ['paper', 'relative'])
def test_pettingzoo_parallel_api(layout):
    parallel_test = pytest.importorskip('pettingzoo.test')
    from usv_formation.batch_env import EpisodeConfig
    from usv_formation.pettingzoo_env import FormationParallelEnv

    env = FormationParallelEnv(load_formation(formation_file('case3')), LIMITS,
                               EpisodeConfig(follower_layout=layout))
    parallel_test.parallel_api_test(env, num_cycles=300)
    observations, _ = env.reset(seed=1)
    assert observations['usv0'].shape == (1,)
    assert env.action_space('usv1').shape == (2,)
