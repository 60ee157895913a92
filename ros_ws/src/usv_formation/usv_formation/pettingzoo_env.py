"""PettingZoo ``ParallelEnv`` over the formation core, one agent per vessel.

Agents are the vessel ids. Spaces are :class:`gymnasium.spaces.Box` in physical units:
the leader acts with ``[turn_rate]`` (rad/s) and observes eq. (16); a follower acts with
``[accel, turn_rate]`` (m/s^2, rad/s) and observes the chosen follower layout (eq. (17) by
default). Rewards are eqs. (21) and (24). Every agent is terminated when the leader reaches
the goal and truncated after ``max_steps`` samples (Algorithm 2). Each reset draws a goal
uniformly in the area from the env's seeded generator unless a fixed goal is given.

This is the only module of the package that imports PettingZoo and Gymnasium.
"""

import functools
import math

from gymnasium import spaces
import numpy as np
from pettingzoo import ParallelEnv

from usv_formation import mdp
from usv_formation.batch_env import EpisodeConfig
from usv_formation.env import FormationEnv
from usv_formation.formation import LEADER

_PI = math.pi
# Bounds of each observation field; speeds are >= 0, so speed ratios are >= -1.
_FIELD_BOUNDS = {
    'goal_bearing_error_rad': (-_PI, _PI),
    'distance_error_ratio': (-1.0, np.inf),
    'angle_error_rad': (-_PI, _PI),
    'speed_error_ratio': (-1.0, np.inf),
    'heading_rad': (-_PI, _PI),
    'followed_speed_error_ratio': (-1.0, np.inf),
    'followed_heading_rad': (-_PI, _PI),
    'relative_heading_rad': (-_PI, _PI),
    'slot_forward_ratio': (-np.inf, np.inf),
    'slot_left_ratio': (-np.inf, np.inf),
}


def _box(layout):
    low, high = zip(*(_FIELD_BOUNDS[field] for field in layout.fields))
    return spaces.Box(np.array(low), np.array(high), dtype=np.float64)


class FormationParallelEnv(ParallelEnv):
    """A formation as a PettingZoo parallel environment.

    Args:
        formation: :class:`usv_formation.formation.Formation`.
        limits: :class:`usv_formation.kinematics.VesselLimits`.
        episode: :class:`usv_formation.batch_env.EpisodeConfig`.
        goal: fixed goal ``(x, y)``; ``None`` draws one per reset.
    """

    metadata = {'name': 'usv_formation_v0', 'render_modes': []}

    def __init__(self, formation, limits, episode=EpisodeConfig(), goal=None):
        self.formation = formation
        self.limits = limits
        self.episode = episode
        self.fixed_goal = goal
        self.possible_agents = list(formation.ids)
        self.agents = []
        self.render_mode = None
        self._roles = {vessel.id: vessel.role for vessel in formation.vessels}
        self._core = FormationEnv(formation, limits, episode, goal=(0.0, 0.0))
        self._rng = np.random.default_rng()

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        """Box of the agent's observation layout."""
        if self._roles[agent] == LEADER:
            return _box(mdp.LEADER_LAYOUT)
        return _box(mdp.follower_layout(self.episode.follower_layout))

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        """``[turn_rate]`` for the leader, ``[accel, turn_rate]`` for a follower."""
        if self._roles[agent] == LEADER:
            bound = np.array([self.limits.leader_turn_rate_max])
        else:
            bound = np.array([self.limits.follower_accel_max,
                              self.limits.follower_turn_rate_max])
        return spaces.Box(-bound, bound, dtype=np.float64)

    def reset(self, seed=None, options=None):
        """Start a new episode; returns ``(observations, infos)``."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        goal = self.fixed_goal
        if goal is None:
            x_min, y_min, x_max, y_max = self.episode.area
            goal = self._rng.uniform((x_min, y_min), (x_max, y_max))
        observations = self._core.reset(goal)
        self.agents = list(self.possible_agents)
        infos = {agent: {'goal': tuple(self._core.goal)} for agent in self.agents}
        return observations, infos

    def step(self, actions):
        """Apply ``actions`` (agent -> action array); missing agents get a zero action."""
        accel = np.zeros(len(self.possible_agents))
        turn_rate = np.zeros(len(self.possible_agents))
        for i, agent in enumerate(self.possible_agents):
            action = np.asarray(actions.get(agent, np.zeros(self.action_space(agent).shape)),
                                dtype=float)
            if self._roles[agent] == LEADER:
                turn_rate[i] = action[0]
            else:
                accel[i], turn_rate[i] = action[0], action[1]
        result = self._core.step(accel, turn_rate)
        terminations = {agent: result.terminated for agent in self.agents}
        truncations = {agent: result.truncated for agent in self.agents}
        infos = {}
        for agent in self.agents:
            infos[agent] = {}
            if agent in result.distance_error:
                infos[agent] = {'distance_error_m': result.distance_error[agent],
                                'angle_error_rad': result.angle_error[agent]}
        observations = {agent: result.observations[agent] for agent in self.agents}
        rewards = {agent: result.rewards[agent] for agent in self.agents}
        if result.terminated or result.truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos
