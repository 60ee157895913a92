"""Table II start geometry, hand-computed observations and rewards, angle wrapping."""

import math

from _paths import formation_file
from hypothesis import given, strategies as st
import numpy as np
import pytest
from usv_formation import classical, kinematics, mdp, metrics
from usv_formation.angles import wrap_angle
from usv_formation.formation import load_formation
from usv_formation.geometry import formation_angle, formation_distance, LEFT, RIGHT

DEG = math.pi / 180.0


def state(x, y, speed, heading_deg):
    return np.array([x, y, speed, heading_deg * DEG])


def test_table_ii_start_geometry():
    formation = load_formation(formation_file('training'))
    start = formation.initial_state()
    for index, side in ((1, LEFT), (2, RIGHT)):
        xn, yn = start[index, :2]
        assert formation_distance(xn, yn, 250.0, 250.0) == pytest.approx(42.43, abs=0.005)
        angle = formation_angle(xn, yn, 250.0, 250.0, math.pi / 2.0, side)
        assert math.degrees(angle) == pytest.approx(135.0, abs=1e-9)


# Pose A: Table II start, goal (450, 450). Goal bearing 45 deg, leader heading 90 deg.
# Left follower (220, 220): d = 30 * sqrt(2) = 42.4264, theta = 135 deg (required 30 m, 150).
# Its slot is at bearing 240 deg from the leader: (235, 250 - 15 sqrt(3)) = (235, 224.0192);
# offset (15, 4.0192) seen from heading 90 deg: forward 4.0192, left -15.
# Pose B: leader (100, 100) heading 180 deg, goal (100, 200): bearing error -90 deg.
# Right follower (100, 130) heading 0, speed 6: d = 30, bearing 90 deg, theta = -(90 - 180)
# = 90 deg, error -60 deg. Slot bearing 180 - 150 = 30 deg: (125.9808, 115), offset
# (25.9808, -15) seen from heading 0: forward 25.9808, left -15. Relative heading wraps to pi.
# Pose C: leader (0, 0) heading -170 deg, goal (-10, 1): bearing 174.2894 deg, error wraps
# from 344.2894 to -15.7106 deg. Left follower (10, -5) heading 100 deg, speed 3, slot 10 m at
# 170 deg: bearing -26.5651 deg, theta = wrap(-26.5651 + 170) = 143.4349 deg, d = sqrt(125).
POSES = [
    {
        'leader': state(250, 250, 5, 90), 'goal': (450, 450), 'leader_obs': -45 * DEG,
        'follower': state(220, 220, 5, 90), 'side': LEFT, 'd': 30.0, 'theta': 150 * DEG,
        'paper': [math.sqrt(2) - 1, -15 * DEG, 0.0, 90 * DEG, 0.0, 90 * DEG],
        'relative': [math.sqrt(2) - 1, -15 * DEG, 0.0, 0.0, 0.0,
                     (30 - 15 * math.sqrt(3)) / 30, -0.5],
        'reward': -(math.sqrt(2) - 1) - 15 * DEG,
    },
    {
        'leader': state(100, 100, 5, 180), 'goal': (100, 200), 'leader_obs': -90 * DEG,
        'follower': state(100, 130, 6, 0), 'side': RIGHT, 'd': 30.0, 'theta': 150 * DEG,
        'paper': [0.0, -60 * DEG, 0.2, 0.0, 0.0, 180 * DEG],
        'relative': [0.0, -60 * DEG, 0.2, math.pi, 0.0, 15 * math.sqrt(3) / 30, -0.5],
        'reward': -60 * DEG,
    },
    {
        'leader': state(0, 0, 5, -170), 'goal': (-10, 1),
        'leader_obs': math.atan2(1, -10) + 170 * DEG - 2 * math.pi,
        'follower': state(10, -5, 3, 100), 'side': LEFT, 'd': 10.0, 'theta': 170 * DEG,
        'paper': [(math.sqrt(125) - 10) / 10, math.atan2(-5, 10) + 170 * DEG - 170 * DEG, -0.4,
                  100 * DEG, 0.0, -170 * DEG],
        'reward': -(math.sqrt(125) - 10) / 10 - abs(math.atan2(-5, 10)),
    },
]


@pytest.mark.parametrize('pose', POSES)
def test_hand_computed_observations_and_rewards(pose):
    leader, goal = pose['leader'], pose['goal']
    assert mdp.leader_observation(leader, *goal) == pytest.approx([pose['leader_obs']])
    reward, reached = mdp.leader_reward(leader, goal[0], goal[1], 5.0)
    assert not reached
    assert reward == pytest.approx(-abs(pose['leader_obs']))
    args = (pose['follower'], leader, pose['side'], pose['d'], pose['theta'])
    for layout in ('paper', 'relative'):
        if layout in pose:
            observation = mdp.follower_observation(*args, 5.0, layout)
            assert observation == pytest.approx(pose[layout], abs=1e-9)
    _, _, distance_error, angle_error = mdp.follower_errors(*args)
    assert mdp.follower_reward(distance_error, angle_error, pose['d']) == pytest.approx(
        pose['reward'])


def test_relative_layout_pose_c():
    pose = POSES[2]
    observation = mdp.follower_observation(pose['follower'], pose['leader'], pose['side'],
                                           pose['d'], pose['theta'], 5.0, 'relative')
    # Slot at bearing -170 + 170 = 0 deg: (10, 0); offset (0, 5) seen from heading 100 deg.
    forward = 5 * math.sin(100 * DEG) / 10
    left = 5 * math.cos(100 * DEG) / 10
    relative_heading = 100 * DEG + 170 * DEG - 2 * math.pi
    assert observation[3:] == pytest.approx([relative_heading, 0.0, forward, left])


def test_the_plan_layout_is_relative_then_the_plans_and_the_slot_and_needs_the_plans():
    pose = POSES[2]
    layout = 'relative_plan_slot_followed_plan'
    args = (pose['follower'], pose['leader'], pose['side'], pose['d'], pose['theta'], 5.0,
            layout)
    horizon = mdp.PLAN_HORIZON
    plan = np.linspace(-0.07, 0.07, horizon)
    ahead = np.linspace(0.1, -0.1, horizon)
    observation = mdp.follower_observation(*args, plan, ahead)
    assert len(observation) == mdp.follower_layout(layout).size == 7 + 2 * horizon + 2
    assert mdp.follower_layout(layout).plan_horizon == horizon
    assert mdp.follower_layout(layout).followed_plan_horizon == horizon
    assert observation[:7] == pytest.approx(mdp.follower_observation(*args[:6], 'relative'))
    assert observation[7:7 + horizon].tolist() == plan.tolist()
    assert observation[7 + horizon:9 + horizon].tolist() == [pose['d'], pose['theta']]
    assert observation[9 + horizon:].tolist() == ahead.tolist()
    # Vectorised over vessels, each follower observes its own slot.
    states = np.stack([pose['follower']] * 2)
    both = mdp.follower_observation(states, np.stack([pose['leader']] * 2), pose['side'],
                                    np.array([30.0, 40.0]), np.array([2.5, 2.8]), 5.0,
                                    layout, np.stack([plan] * 2),
                                    np.stack([ahead] * 2))
    assert both[:, 7 + horizon:9 + horizon].tolist() == [[30.0, 2.5], [40.0, 2.8]]
    with pytest.raises(ValueError, match='none was given'):
        mdp.follower_observation(*args)
    with pytest.raises(ValueError, match=f'{horizon} leader plan entries'):
        mdp.follower_observation(*args, plan[:-1], ahead)


def classical_leader_run(goal, samples, horizon=mdp.PLAN_HORIZON):
    """Fly the classical leader to ``goal``; return its turn commands and its plans."""
    limits = kinematics.VesselLimits()
    bounds = kinematics.action_bounds([True], limits)

    def turn_rate_of(leader):
        return float(classical.leader_action(leader, np.asarray(goal), limits))

    leader = np.array([[250.0, 250.0, 5.0, math.pi / 2.0]])
    sent, plans = [], []
    for _ in range(samples):
        plans.append(mdp.leader_plan(turn_rate_of, leader[0], limits, horizon))
        sent.append(turn_rate_of(leader[0]))
        leader = kinematics.step(leader, np.zeros(1), np.array(sent[-1:]), bounds,
                                 limits.sample_time)
    return sent, plans


def test_the_leader_plan_is_the_commands_the_leader_then_sends():
    sent, plans = classical_leader_run((50.0, 50.0), 40)
    assert max(map(abs, sent)) == pytest.approx(kinematics.VesselLimits().leader_turn_rate_max)
    for k in range(40 - mdp.PLAN_HORIZON):
        assert plans[k].tolist() == sent[k:k + mdp.PLAN_HORIZON]


def test_a_later_steps_window_of_a_longer_plan_is_that_steps_plan():
    _, plans = classical_leader_run((450.0, 50.0), 30)
    _, long_plans = classical_leader_run((450.0, 50.0), 30, mdp.PLAN_HORIZON + mdp.PLAN_RELAY)
    for k in range(mdp.PLAN_RELAY, 30):
        for age in range(mdp.PLAN_RELAY + 1):
            window, missing = mdp.plan_window(long_plans[k - age], k - age, k)
            assert (window.tolist(), missing) == (plans[k].tolist(), 0), (k, age)
    # Beyond the relay the window holds the plan's last entry.
    window, missing = mdp.plan_window(long_plans[0], 0, mdp.PLAN_RELAY + 3)
    assert missing == 3
    assert window.tolist() == long_plans[0][mdp.PLAN_RELAY + 3:].tolist() + [
        long_plans[0][-1]] * 3


def test_the_leader_planner_rolls_one_step_per_sample_and_equals_a_full_roll():
    limits = kinematics.VesselLimits()
    bounds = kinematics.action_bounds([True], limits)
    horizon = mdp.PLAN_HORIZON + mdp.PLAN_RELAY
    planner = mdp.LeaderPlanner(limits, horizon)
    calls = []

    def law_to(goal):
        def turn_rate_of(leader):
            calls.append(1)
            return float(classical.leader_action(leader, np.asarray(goal), limits))
        return turn_rate_of

    leader = np.array([[250.0, 250.0, 5.0, math.pi / 2.0]])
    goal = (450.0, 50.0)
    for k in range(30):
        # A deeper formation from step 10 on: the whole longer plan is rolled.
        length = horizon if k < 10 else horizon + 3
        if k == 20:
            goal = (50.0, 450.0)    # a new goal: the whole plan is rolled again
        if k == 25:
            leader = leader + [[0.5, 0.0, 0.0, 0.0]]    # off the predicted path: the same
        del calls[:]
        plan = planner.plan(law_to(goal), leader[0], goal, None if k < 10 else length)
        assert len(calls) == (length if k in (0, 10, 20, 25) else 1), k
        assert plan.tolist() == mdp.leader_plan(law_to(goal), leader[0], limits,
                                                length).tolist(), k
        leader = kinematics.step(leader, np.zeros(1), plan[:1], bounds, limits.sample_time)


def test_plan_window_refuses_a_short_plan_and_one_from_a_later_step():
    with pytest.raises(ValueError, match='0 entries, the model observes 10'):
        mdp.plan_window([], 4, 4)
    with pytest.raises(ValueError, match='made at step 5, after step 4'):
        mdp.plan_window(np.zeros(20), 5, 4)


def test_leader_reward_zero_at_goal():
    reward, reached = mdp.leader_reward(state(0, 0, 5, 0), 0.0, 4.9, 5.0)
    assert reached and reward == 0.0


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_wrap_angle_range_and_equivalence(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi < wrapped <= math.pi
    turns = (angle - wrapped) / (2 * math.pi)
    assert turns == pytest.approx(round(turns), abs=1e-6)


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_wrap_angle_is_idempotent(angle):
    assert wrap_angle(wrap_angle(angle)) == pytest.approx(wrap_angle(angle), abs=1e-12)


def test_wrap_angle_maps_minus_pi_to_plus_pi():
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(np.array([-math.pi, 3 * math.pi]))[0] == math.pi


def test_the_plan_layout_needs_the_followed_vessels_plan_of_the_right_length():
    pose = POSES[2]
    args = (pose['follower'], pose['leader'], pose['side'], pose['d'], pose['theta'], 5.0)
    plan = np.linspace(-0.07, 0.07, mdp.PLAN_HORIZON)
    ahead = np.linspace(0.1, -0.1, mdp.PLAN_HORIZON)
    layout = 'relative_plan_slot_followed_plan'
    with pytest.raises(ValueError, match=f'{layout!r} observes the plan of the followed'):
        mdp.follower_observation(*args, layout, plan)
    # A plan one entry short would shift every input after it; it is refused instead.
    with pytest.raises(ValueError, match=f'{layout!r} observes 10 entries of the followed '
                       r"vessel's plan, got an array of shape \(9,\)"):
        mdp.follower_observation(*args, layout, plan, ahead[:-1])


# From the Table II leader start, (303, 196) lies inside the right turning circle and
# (158, 214) inside the left one (centres (321.6, 250) and (178.4, 250), radius 71.6 m);
# the corner goals and a goal dead ahead do not.
INSIDE_GOALS = ((303.0, 196.0), (158.0, 214.0))
OUTSIDE_GOALS = ((450.0, 450.0), (50.0, 450.0), (50.0, 50.0), (450.0, 50.0), (250.0, 300.0))


def test_sampled_turns_at_the_limit_run_along_the_kinematics_turning_circle():
    limits = kinematics.VesselLimits()
    bounds = kinematics.action_bounds([True], limits)
    start = np.array([[250.0, 250.0, 5.0, math.pi / 2.0]])
    for side in (1.0, -1.0):
        cx, cy, radius = kinematics.turning_circle(250.0, 250.0, math.pi / 2.0, side, 5.0,
                                                   limits.leader_turn_rate_max,
                                                   limits.sample_time)
        leader = start
        for _ in range(100):
            assert math.hypot(leader[0, 0] - cx, leader[0, 1] - cy) == pytest.approx(
                radius, abs=1e-9)
            leader = kinematics.step(leader, np.zeros(1),
                                     np.array([side * limits.leader_turn_rate_max]), bounds,
                                     limits.sample_time)


def test_goals_inside_the_leaders_turning_circle_are_told_apart_one_by_one_and_batched():
    limits = kinematics.VesselLimits()
    leader = state(250.0, 250.0, 5.0, 90.0)
    goals = np.array(INSIDE_GOALS + OUTSIDE_GOALS)
    expected = [True] * len(INSIDE_GOALS) + [False] * len(OUTSIDE_GOALS)
    bound = (limits.leader_turn_rate_max, limits.sample_time)
    assert [bool(mdp.goal_inside_turning_circle(leader, gx, gy, *bound))
            for gx, gy in goals] == expected
    batched = mdp.goal_inside_turning_circle(np.stack([leader] * len(goals)), goals[:, 0],
                                             goals[:, 1], *bound)
    assert batched.tolist() == expected
    held = mdp.escape_turning_circle(np.full(len(goals), 0.05), np.stack([leader] * len(goals)),
                                     goals[:, 0], goals[:, 1], *bound)
    assert held.tolist() == [0.0] * len(INSIDE_GOALS) + [0.05] * len(OUTSIDE_GOALS)
    # A leader bounded below its vessel limit turns on a wider circle: 150 m to the right of
    # it, beyond the 143.2 m of 4 deg/s, is inside that of 3.5 deg/s (163.7 m across).
    beside = (400.0, 250.0)
    assert not mdp.goal_inside_turning_circle(leader, *beside, *bound)
    assert mdp.goal_inside_turning_circle(leader, *beside, math.radians(3.5), 1.0)


@pytest.mark.parametrize('goal', INSIDE_GOALS)
def test_a_leader_reaches_a_goal_inside_its_turning_circle_where_turning_alone_circles(goal):
    limits = kinematics.VesselLimits()
    bounds = kinematics.action_bounds([True], limits)

    def closest_approach(turn_rate_of):
        leader = np.array([[250.0, 250.0, 5.0, math.pi / 2.0]])
        closest = math.inf
        for _ in range(300):
            closest = min(closest, float(mdp.goal_distance(leader[0], *goal)))
            leader = kinematics.step(leader, np.zeros(1), np.array([turn_rate_of(leader[0])]),
                                     bounds, limits.sample_time)
        return closest

    def turning_alone(leader):
        error = mdp.goal_bearing_error(leader, *goal) / limits.sample_time
        return float(np.clip(error, -limits.leader_turn_rate_max, limits.leader_turn_rate_max))

    assert closest_approach(turning_alone) > 10.0
    assert closest_approach(
        lambda leader: float(classical.leader_action(leader, np.asarray(goal), limits))) < 5.0


def test_a_leader_eases_out_of_its_turn_far_from_the_goal_and_not_near_it():
    leader = state(250.0, 250.0, 5.0, 90.0)
    limit = 4.0 * DEG
    for side in (1.0, -1.0):
        # 200 m out, 10 deg to the side: at most sqrt(2 x 4 deg/s / 24 s x 10 deg) = 1.83
        # deg/s, in the command's own sense.
        bearing = (90.0 + side * 10.0) * DEG
        goal = (250.0 + 200.0 * math.cos(bearing), 250.0 + 200.0 * math.sin(bearing))
        bound = math.sqrt(2.0 * limit / 24.0 * 10.0 * DEG)
        for command, expected in ((side * limit, side * bound),
                                  (side * 0.5 * DEG, side * 0.5 * DEG),
                                  (-side * limit, -side * bound)):
            assert float(mdp.ease_out_of_turn(command, leader, *goal, limit, 24.0)) == (
                pytest.approx(expected))
        assert float(mdp.ease_out_of_turn(side * limit, leader, *goal, limit, 0.0)) == (
            side * limit)
    # Within EASE_OUT_DISTANCE_FACTOR x 5 m/s x 24 s = 120 m of the goal, the law as it is.
    near = (250.0 + 110.0 * math.cos(100.0 * DEG), 250.0 + 110.0 * math.sin(100.0 * DEG))
    assert float(mdp.ease_out_of_turn(limit, leader, *near, limit, 24.0)) == limit
    batched = mdp.ease_out_of_turn(np.full(2, limit), np.stack([leader, leader]),
                                   np.array([goal[0], near[0]]), np.array([goal[1], near[1]]),
                                   limit, 24.0)
    assert batched.tolist() == pytest.approx([bound, limit])


OTHER_GOALS = ((480.0, 300.0), (300.0, 20.0), (20.0, 200.0), (150.0, 480.0))


@pytest.mark.parametrize('goal', OUTSIDE_GOALS[:4] + OTHER_GOALS)
def test_a_leader_that_eases_out_spreads_its_exit_and_reaches_its_goal_in_time(goal):
    limits = kinematics.VesselLimits()
    bounds = kinematics.action_bounds([True], limits)
    start = state(250.0, 250.0, 5.0, 90.0)

    def run(ease_out_s):
        leader, turns = start[None], []
        while mdp.goal_distance(leader[0], *goal) > 5.0 and len(turns) < 300:
            turn = mdp.ease_out_of_turn(classical.leader_action(leader[0], goal, limits),
                                        leader[0], *goal, limits.leader_turn_rate_max,
                                        ease_out_s)
            turns.append(float(turn))
            leader = kinematics.step(leader, np.zeros(1), np.array([turn]), bounds,
                                     limits.sample_time)
        return np.abs(turns)

    def exit_samples(turns):
        return int(np.sum((turns > 0.05 * DEG) & (turns < 0.95 * limits.leader_turn_rate_max)))

    # Ramped down over 24 s, the turn's end spans most of those 24 samples.
    sharp, eased = run(0.0), run(24.0)
    assert exit_samples(sharp) <= 1 < 15 <= exit_samples(eased)
    ratio = metrics.leader_time_ratio(len(eased), start, goal, limits.formation_speed,
                                      limits.leader_turn_rate_max, limits.sample_time)
    assert ratio <= 1.05
