"""Distributed DDPG for a USV formation: Section 3.2 and Algorithm 1 of the paper.

One actor-critic per role (leader, left follower, right follower), each learning from its
own observation and reward while all vessels act together in the training formation
(Table II triangle) with a new random goal per episode. Reads top to bottom like CleanRL's
``ddpg_continuous_action.py``::

    ros2 run usv_policy train                       # params/training.yaml
    ros2 run usv_policy train --seed 3 --set total_steps=2000 --run-name quick
    ros2 run usv_policy train --resume checkpoints/<run>/latest.pt

The three roles are trained as one *ensemble*: their parameters are stacked along a
leading "role" axis and every layer is a batched matrix product, so one fused update trains
all three with a third of the Python and kernel-launch overhead. Roles never share
parameters or gradients (the losses are summed over independent parameter sets, and Adam
is element-wise), so this is exactly three independent DDPG learners. The leader's
one-entry observation is zero-padded to the follower size and its action has a single
entry (the turn rate); the padded action entry is masked to zero everywhere.

Departures from the paper are named fields of :class:`TrainConfig`; their defaults are the
paper's values, and ``params/training.yaml`` states (and comments) the values we ship.
"""

import argparse
import contextlib
import dataclasses
from dataclasses import dataclass, field
import math
import os
import random
import subprocess
import sys
import time
import warnings

import numpy as np
import torch
from torch import nn
from usv_formation import formation as formation_lib, kinematics, mdp
from usv_formation.angles import wrap_angle
from usv_formation.batch_env import BatchFormationEnv, EpisodeConfig
from usv_formation.geometry import slot_position
import yaml

ROLES = ('leader', 'left', 'right')
LEADER, LEFT, RIGHT = 0, 1, 2
ACTIONS = {
    'leader': (('turn_rate', 'rad/s'),),
    'left': (('acceleration', 'm/s^2'), ('turn_rate', 'rad/s')),
    'right': (('acceleration', 'm/s^2'), ('turn_rate', 'rad/s')),
}
METADATA_VERSION = 1
# What --resume and --export-only may change of a checkpoint's config: where and what to export.
EXPORT_OPTIONS = ('export_dir', 'export_actor')
# The observation entry option turn_feedforward adds to a follower's turn rate.
FEEDFORWARD_FIELD = 'followed_turn_rate_rad_s'


@dataclass
class TrainConfig:
    """Every training parameter; defaults are the paper's, ``params/training.yaml`` ours.

    Paper (Tables I and II, Section 3.2):
        actor_lr, critic_lr, tau, gamma, buffer_size, batch_size, hidden: Table I.
        ou_mu, ou_theta, ou_sigma: eq. (25), in the normalised action space [-1, 1].
        max_steps, goal_tolerance, area: Table II and Section 4.1.
        formation, vessels: the training triangle and the vessel limits.

    Departures (named, each argued in ``models/TRAINING.md``):
        num_envs: parallel formations stepped together (paper: 1).
        updates_per_step: gradient updates per batched env step (paper: 1).
        target_noise, target_noise_clip: Gaussian noise of standard deviation
            ``target_noise``, clipped to +-``target_noise_clip``, added to the target
            actor's normalised action in the critic's target (paper: 0; TD3's target policy
            smoothing, Fujimoto et al. 2018), so the critic cannot fit a narrow peak that
            the actor then chases from one sample to the next.
        policy_delay: the actors and all target networks are updated once every
            ``policy_delay`` critic updates (paper: 1; TD3's delayed policy update).
        n_step: the critic learns from ``n_step``-sample returns, ``sum_i gamma^i r_t+i``
            bootstrapped with ``gamma^n_step`` (paper: 1; the n-step returns of D4PG, Barth-
            Maron et al. 2018), cut at the end of an episode. A follower that is far off its
            slot needs several samples to show the worth of a manoeuvre; one-sample targets
            pass that back one sample per update.
        follower_layout: observation layout of the followers (paper: ``'paper'``).
        obs_scale: fixed multiplier of every observation entry, baked into the export
            (paper: 1); the same for every entry so the layout's units are kept.
        reward_scale: multiplier of every reward before it is learned from (paper: 1).
        turn_feedforward: a follower's turn rate is the followed vessel's turn rate over
            the last sample plus the actor's output, clipped to the bound (paper: the
            actor's output alone); needs a layout with ``followed_turn_rate_rad_s``. A
            rigid formation turns every vessel at the same rate, so the actor learns only
            the correction, where a policy that must produce the whole rate keeps an angle
            error in a sustained turn (a proportional law following a ramp). Baked into the
            exported module.
        angle_weight: lambda_theta of eq. (24), the weight of a follower's angle error
            (paper: 1, as lambda_d); the distance weight stays 1.
        heading_weight: a follower's reward of eq. (24) minus ``heading_weight`` times
            ``|wrap(phi_n - phi_m)|`` (paper: 0). Heading alignment is what a rigid
            formation has in steady state; penalising overshoot keeps chains of followers
            from amplifying each other's heading swings.
        team_weight: a follower learns from its reward of eq. (24) plus ``team_weight``
            times the sum of the rewards of the followers that follow it (paper: 0). Its
            heading sets their slots, so a heading swing of a vessel that is catching up
            moves every slot behind it; the term makes that cost visible to the vessel
            that causes it. The Fig. 10 statistics keep eq. (24).
        smoothness_weight: the followers' actor loss plus ``smoothness_weight`` times the
            mean squared change of their normalised action from one sample to the next,
            ``|mu(s_t) - mu(s_t+1)|^2`` over replayed transitions (paper: 0; the temporal
            term of CAPS, Mysore et al. 2021). The critic and the rewards are unchanged; it
            targets a period-2 limit cycle the followers fall into in sustained turns.
        noise_final: OU sigma decays linearly to ``noise_final * ou_sigma`` (paper: 1).
        lr_final: both learning rates decay linearly to ``lr_final`` times their
            initial value (paper: 1, constant).
        start_jitter_m, start_heading_jitter_deg, start_speed_jitter: a fraction
            ``start_jitter_fraction`` of the episodes starts with each follower moved
            uniformly within this radius / heading / speed of its Table II start
            (paper: 0, always the Table II start).
        far_start_fraction, far_start_scale: a fraction ``far_start_fraction`` of those
            episodes multiplies all three by ``far_start_scale`` (paper: 0), so that a few
            rollouts start far from the shape (followers crossing each other's paths to
            their slots) while most start near it, as a formation mostly flies.
        start_chained_fraction: a fraction of those episodes that are not far ones moves
            each follower by the offset of the vessel it follows as well as by its own, so
            that the offsets add up down a chain, as where every vessel takes station off
            the vessel ahead as that one starts (paper: 0; otherwise each is moved off its
            own start alone).
        slot_fraction, slot_distance_range, slot_angle_deg_range: a fraction
            ``slot_fraction`` of the episodes gives each follower a required distance and
            angle drawn uniformly from these ranges instead of the training formation's
            (Table II: 42.43 m and 135 deg), from the formation's start positions, so off
            its slot (paper: 0). Added vessels fly other shapes (30 m and 150 deg in Tables
            III to V) and start away from them.
        slot_shared_fraction: a fraction of those episodes gives all its followers one
            drawn slot, as the formations of Tables III to V and every formation file of
            ours share one slot; the others draw one per follower (paper: 0).
        slot_start_fraction: a fraction of those episodes starts each follower in its drawn
            slot around the vessel it follows as that one starts, rank by rank from the
            leader, before the start jitter (paper: 0; otherwise the drawn slots start from
            the formation's start positions, so the deeper a follower, the further off).
        init_from: path of a checkpoint whose actors, critics and target networks start
            this run instead of a fresh initialisation (paper: ''), for a second curriculum
            stage on another formation; its replay memory, optimiser state and step count
            are not taken, so this run's schedules start over.
        widen_inputs: allow ``init_from`` to come from a run whose follower layout's fields
            are a prefix of ``follower_layout``'s (``'relative'`` -> ``'relative_rate'``):
            the first-layer weights of the added inputs start at zero, so the networks
            start out computing exactly what the source's did and learn to use the new
            inputs from there (paper: no such stage).
        frozen_roles: roles (``'leader'``, ``'left'``, ``'right'``) whose actor and critic
            get no gradient in this run (paper: none): a curriculum stage that teaches the
            followers a new formation keeps the leader it was given, which still explores.
        export_actor: which actor is exported, ``'online'`` (the one the policy gradient
            trains; paper) or ``'target'`` (its soft-updated copy, a Polyak average of the
            online actor over about ``1 / tau`` updates, so the update noise of the last
            steps is averaged out).
        leader_turn_rate_cap_deg: the leader's actor outputs ``tanh`` times this turn rate,
            deg/s, instead of times its vessel limit (paper: 0, the limit of Table II). The
            followers of a long turn reach their vessel's limit too and, a rank or two down
            the chain, fall behind their slots; a leader that turns a little below that
            limit leaves them the margin. The time-ratio bar still measures the leader
            against the vessel limit. Baked into the exported leader.
        learning_starts: transitions per role collected before the first update.
        hidden_matmul: ``'bfloat16'`` runs the 400 x 300 products in bfloat16,
            parameters and the other layers stay float32 (paper: float32); ``'auto'``
            takes bfloat16 on a CPU that multiplies it in hardware (AMX or AVX-512 BF16)
            and float32 elsewhere, where bfloat16 is emulated and an update costs 9 times
            as much (:func:`resolve_hidden_matmul`). The run's config records the choice.

    Bookkeeping:
        seed, total_steps (batched env steps), run_name, checkpoint_dir,
        checkpoint_every (env steps), log_every_s (seconds), threads (torch threads),
        export_dir (where ``<role>.pt`` and ``<role>.json`` are written at the end).
    """

    seed: int = 1
    formation: str = 'params/formations/training.yaml'
    vessels: str = 'params/vessels.yaml'
    total_steps: int = 20000
    actor_lr: float = 1e-4
    critic_lr: float = 1e-3
    tau: float = 0.001
    gamma: float = 0.99
    buffer_size: int = 100000
    batch_size: int = 128
    hidden: list = field(default_factory=lambda: [400, 300])
    ou_mu: float = 0.0
    ou_theta: float = 0.15
    ou_sigma: float = 0.2
    max_steps: int = 200
    goal_tolerance: float = 5.0
    area: list = field(default_factory=lambda: [0.0, 0.0, 500.0, 500.0])
    num_envs: int = 1
    updates_per_step: int = 1
    target_noise: float = 0.0
    target_noise_clip: float = 0.5
    policy_delay: int = 1
    n_step: int = 1
    follower_layout: str = 'paper'
    obs_scale: float = 1.0
    reward_scale: float = 1.0
    turn_feedforward: bool = False
    angle_weight: float = 1.0
    heading_weight: float = 0.0
    team_weight: float = 0.0
    smoothness_weight: float = 0.0
    noise_final: float = 1.0
    lr_final: float = 1.0
    start_jitter_fraction: float = 0.0
    start_jitter_m: float = 0.0
    start_heading_jitter_deg: float = 0.0
    start_speed_jitter: float = 0.0
    far_start_fraction: float = 0.0
    far_start_scale: float = 1.0
    start_chained_fraction: float = 0.0
    slot_fraction: float = 0.0
    slot_distance_range: list = field(default_factory=lambda: [25.0, 50.0])
    slot_angle_deg_range: list = field(default_factory=lambda: [120.0, 165.0])
    slot_shared_fraction: float = 0.0
    slot_start_fraction: float = 0.0
    goal_band_fraction: float = 0.0
    goal_band_distance_m: list = field(default_factory=lambda: [180.0, 260.0])
    goal_band_bearing_deg: list = field(default_factory=lambda: [60.0, 120.0])
    init_from: str = ''
    widen_inputs: bool = False
    frozen_roles: list = field(default_factory=list)
    export_actor: str = 'online'
    leader_turn_rate_cap_deg: float = 0.0
    learning_starts: int = 1000
    hidden_matmul: str = 'float32'
    run_name: str = ''
    checkpoint_dir: str = 'checkpoints'
    checkpoint_every: int = 5000
    log_every_s: float = 10.0
    threads: int = 2
    export_dir: str = 'models'

    @classmethod
    def from_yaml(cls, path, overrides=()):
        """Load ``path`` and apply ``key=value`` overrides (values parsed as YAML)."""
        return load_config(cls, path, overrides)


def load_config(cls, path, overrides=()):
    """Build the dataclass ``cls`` from YAML file ``path`` and ``key=value`` overrides.

    Raises:
        ValueError: naming an unknown option or one of the wrong type.
    """
    values = {}
    if path:
        with open(path, encoding='utf-8') as stream:
            values = yaml.safe_load(stream) or {}
    for item in overrides:
        key, sep, text = item.partition('=')
        if not sep:
            raise ValueError(f'--set expects key=value, got {item!r}')
        values[key.strip()] = yaml.safe_load(text)
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f'{path}: unknown option(s) {unknown}')
    config = cls(**values)
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        value = getattr(config, f.name)
        if type(default) is float and type(value) in (int, str):
            # YAML 1.1 reads 1e-4 (no dot) as a string; a float option takes it as a number.
            with contextlib.suppress(ValueError):
                value = float(value)
                setattr(config, f.name, value)
        if type(value) is not type(default):
            raise ValueError(f'option {f.name} must be {type(default).__name__}, got {value!r}')
    return config


class EnsembleLinear(nn.Module):
    """``members`` independent linear layers applied as one batched matrix product."""

    def __init__(self, members, in_features, out_features, init_scale=None, dtype=None):
        super().__init__()
        self.dtype = dtype
        bound = init_scale if init_scale is not None else 1.0 / math.sqrt(in_features)
        self.weight = nn.Parameter(torch.empty(members, in_features, out_features)
                                   .uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(members, 1, out_features).uniform_(-bound, bound))

    def forward(self, x):
        """Map ``(members, batch, in)`` to ``(members, batch, out)``."""
        if self.dtype is None:
            return torch.baddbmm(self.bias, x, self.weight)
        return torch.bmm(x.to(self.dtype), self.weight.to(self.dtype)).float() + self.bias


def mlp(members, sizes, hidden_dtype=None, final_init=3e-3):
    """Ensemble MLP with ReLU hidden layers; the last layer starts near zero (DDPG paper).

    ``hidden_dtype`` (e.g. ``torch.bfloat16``) is the matrix-product precision of the
    hidden-to-hidden layers only; the input and output layers and all parameters stay
    float32, so Q values and actions keep full precision.
    """
    layers = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        last = i == len(sizes) - 2
        inner = 0 < i < len(sizes) - 2
        layers.append(EnsembleLinear(members, n_in, n_out, final_init if last else None,
                                     hidden_dtype if inner else None))
        if not last:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Ensemble actor: scaled observation -> normalised action in [-1, 1]."""

    def __init__(self, obs_size, hidden, action_mask, hidden_dtype=None):
        super().__init__()
        self.net = mlp(len(ROLES), [obs_size, *hidden, 2], hidden_dtype)
        self.register_buffer('mask', action_mask)

    def forward(self, obs):
        """``obs`` ``(roles, batch, obs_size)`` -> ``(roles, batch, 2)``, masked."""
        return torch.tanh(self.net(obs)) * self.mask


class Critic(nn.Module):
    """Ensemble critic: Q(scaled observation, normalised action)."""

    def __init__(self, obs_size, hidden, hidden_dtype=None):
        super().__init__()
        self.net = mlp(len(ROLES), [obs_size + 2, *hidden, 1], hidden_dtype)

    def forward(self, obs, action):
        """``(roles, batch, obs_size)``, ``(roles, batch, 2)`` -> ``(roles, batch, 1)``."""
        return self.net(torch.cat([obs, action], dim=-1))


class ReplayBuffer:
    """One ring buffer per role of ``capacity`` transitions (Table I: 100000).

    Each transition keeps the discount of its bootstrap, ``gamma`` to the power of the
    samples its reward sums (option ``n_step``; ``gamma`` itself for one-sample returns);
    ``gamma`` fills it for a memory saved before it had one.
    """

    def __init__(self, capacity, obs_size, gamma):
        self.capacity = capacity
        self.gamma = gamma
        roles = len(ROLES)
        self.obs = torch.zeros(roles, capacity, obs_size)
        self.next_obs = torch.zeros(roles, capacity, obs_size)
        self.action = torch.zeros(roles, capacity, 2)
        self.reward = torch.zeros(roles, capacity, 1)
        self.done = torch.zeros(roles, capacity, 1)
        self.discount = torch.zeros(roles, capacity, 1)
        self.position = np.zeros(roles, dtype=np.int64)
        self.size = np.zeros(roles, dtype=np.int64)

    def add(self, role, obs, action, reward, next_obs, terminated, discount):
        """Store a batch of one role's transitions (arrays with a leading batch axis)."""
        count = len(obs)
        index = torch.from_numpy((self.position[role] + np.arange(count)) % self.capacity)
        self.obs[role, index] = torch.as_tensor(obs, dtype=torch.float32)
        self.action[role, index] = torch.as_tensor(action, dtype=torch.float32)
        self.reward[role, index, 0] = torch.as_tensor(reward, dtype=torch.float32)
        self.next_obs[role, index] = torch.as_tensor(next_obs, dtype=torch.float32)
        self.done[role, index, 0] = torch.as_tensor(terminated, dtype=torch.float32)
        self.discount[role, index, 0] = torch.as_tensor(discount, dtype=torch.float32)
        self.position[role] = (self.position[role] + count) % self.capacity
        self.size[role] = min(self.size[role] + count, self.capacity)

    def sample(self, batch_size, generator):
        """Uniform minibatch per role, tensors ``(roles, batch, ...)``."""
        sizes = torch.as_tensor(self.size, dtype=torch.float32)[:, None]
        index = (torch.rand(len(ROLES), batch_size, generator=generator) * sizes).long()
        role = torch.arange(len(ROLES))[:, None]
        return (self.obs[role, index], self.action[role, index], self.reward[role, index],
                self.next_obs[role, index], self.done[role, index],
                self.discount[role, index])

    def state_dict(self):
        """Everything needed to resume."""
        return {k: getattr(self, k) for k in ('obs', 'next_obs', 'action', 'reward', 'done',
                                              'discount', 'position', 'size')}

    def load_state_dict(self, state):
        """Restore :meth:`state_dict` (one written before ``discount`` existed: ``gamma``)."""
        for key, value in state.items():
            setattr(self, key, value)
        if 'discount' not in state:
            self.discount = torch.full_like(self.reward, self.gamma)


class NStepReturns:
    """Turns one role's one-sample transitions into ``steps``-sample ones (option ``n_step``).

    Rows are that role's vessels of every copy, in the same order at every call. A row's
    transition from sample ``t`` is complete at ``t + steps - 1``, or earlier when its
    episode ends; it then carries ``sum_i gamma^i r_t+i``, the observation after its last
    reward, that sample's ``terminated`` and the discount ``gamma^m`` of its ``m`` rewards.
    Episodes in flight when the run stops are not stored, as with one-sample returns.
    """

    def __init__(self, steps, gamma):
        self.steps = steps
        self.gamma = gamma
        self.history = []
        self.age = None

    def add(self, obs, action, reward, next_obs, terminated, done):
        """Take sample ``t``; return ``(obs, action, return, next_obs, terminated, discount)``.

        ``done`` flags rows whose episode ended at this sample (terminated or truncated).
        """
        if self.age is None:
            self.age = np.zeros(len(obs), dtype=np.int64)
        self.history = (self.history + [(obs, action, reward)])[-self.steps:]
        self.age = np.minimum(self.age + 1, self.steps)
        out = []
        for m in range(1, self.steps + 1):
            rows = np.flatnonzero((self.age >= m) & ((m == self.steps) | done))
            if not rows.size:
                continue
            first = self.history[-m]
            value = sum(self.gamma ** i * self.history[i - m][2][rows] for i in range(m))
            out.append((first[0][rows], first[1][rows], value, next_obs[rows],
                        terminated[rows], np.full(rows.size, self.gamma ** m)))
        self.age[done] = 0
        if not out:
            return None
        return tuple(np.concatenate(column) for column in zip(*out))


class OrnsteinUhlenbeck:
    """Eq. (25): ``N_{t+1} = N_t + theta (mu - N_t) + sigma N(0, 1)``, N_1 = 0.

    One independent process per entry of ``shape``; :meth:`reset` zeroes the processes of
    the episodes that ended (Algorithm 1 starts a new process every episode).
    """

    def __init__(self, shape, mu, theta, sigma, rng):
        self.mu, self.theta, self.sigma = mu, theta, sigma
        self.rng = rng
        self.value = np.zeros(shape)

    def __call__(self, sigma_scale=1.0):
        """Advance one step and return the new value (``sigma`` scaled by ``sigma_scale``)."""
        self.value = (self.value + self.theta * (self.mu - self.value)
                      + self.sigma * sigma_scale * self.rng.standard_normal(self.value.shape))
        return self.value

    def reset(self, mask):
        """Zero the processes selected by the boolean ``mask`` over the leading axis."""
        self.value[mask] = 0.0


# CPU flags of hardware bfloat16 matrix products; without them torch emulates bfloat16.
NATIVE_BFLOAT16_FLAGS = ('amx_bf16', 'avx512_bf16')
HIDDEN_DTYPES = {'float32': None, 'bfloat16': torch.bfloat16}


def cpu_flags(path='/proc/cpuinfo'):
    """Return the CPU's feature flags as Linux lists them (empty where it does not)."""
    try:
        with open(path, encoding='utf-8') as stream:
            for line in stream:
                if line.startswith('flags'):
                    return set(line.partition(':')[2].split())
    except OSError:
        pass
    return set()


def resolve_hidden_matmul(value, flags):
    """Return the precision ``'float32'`` or ``'bfloat16'`` that option ``value`` asks for.

    ``'auto'`` is bfloat16 where ``flags`` (:func:`cpu_flags`) hold one of
    :data:`NATIVE_BFLOAT16_FLAGS`, else float32: emulated, a bfloat16 product of 128 x 400
    by 400 x 300 takes 32 ms against 1.5 ms in float32 (AMD EPYC with AVX2, session 17).

    Raises:
        ValueError: ``value`` is none of ``'auto'``, ``'float32'``, ``'bfloat16'``.
    """
    if value == 'auto':
        return 'bfloat16' if set(NATIVE_BFLOAT16_FLAGS) & set(flags) else 'float32'
    if value not in HIDDEN_DTYPES:
        raise ValueError(f"option hidden_matmul must be 'auto', 'float32' or 'bfloat16', "
                         f'got {value!r}')
    return value


def seed_everything(seed):
    """Seed python, numpy and torch; return the numpy generator of this run."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    return np.random.default_rng(seed)


def git_commit():
    """``git rev-parse HEAD`` or ``'uncommitted'`` (no repository or no commit yet)."""
    try:
        out = subprocess.run(['git', 'rev-parse', 'HEAD'], capture_output=True, text=True,
                             check=True, timeout=10)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return 'uncommitted'


class TrainingFormation:
    """The batched env of the core plus the role bookkeeping and start randomisation.

    Wraps :class:`usv_formation.batch_env.BatchFormationEnv` (whose auto-reset puts every
    ended copy back at the formation's start) and, for a fraction of the new episodes,
    moves the followers' start states (option ``start_jitter_*``). Only the env's public
    ``state``, ``previous_state``, ``distance``, ``angle`` and ``observe()`` are used, so the
    MDP is the core's own. Option ``slot_*`` gives the followers of a fraction of the new
    episodes new slots.
    """

    def __init__(self, config, formation, limits, rng):
        self.config = config
        self.rng = rng
        self.env = BatchFormationEnv(
            formation, limits, config.num_envs,
            EpisodeConfig(max_steps=config.max_steps, goal_tolerance=config.goal_tolerance,
                          area=tuple(config.area), follower_layout=config.follower_layout,
                          angle_weight=config.angle_weight),
            seed=int(rng.integers(2**31)))
        topology = formation.topology()
        self.followers = topology.follower_index
        self.leader = int(np.flatnonzero(topology.is_leader)[0])
        self.side = topology.side[self.followers]
        self.followed = topology.followed[self.followers]
        self.follower_role = np.where(self.side > 0, LEFT, RIGHT)
        # followed_by[i, j] = 1 where follower j follows follower i (option team_weight).
        self.followed_by = (self.followed[None, :] == self.followers[:, None]).astype(float)
        # Column of the vessel each follower follows among the followers (-1: the leader);
        # the followers are in topological order, so the vessel ahead's column comes first.
        column = {vessel: j for j, vessel in enumerate(self.followers)}
        self.followed_column = np.array([column.get(m, -1) for m in self.followed])
        self.bounds = kinematics.action_bounds(topology.is_leader, limits)
        self.num_vessels = len(formation.vessels)
        self.paper_distance = self.env.distance[0].copy()
        self.paper_angle = self.env.angle[0].copy()

    def _jitter(self, mask):
        """Move the followers' start of the copies in ``mask`` (option ``start_jitter_*``)."""
        config = self.config
        chosen = mask & (self.rng.random(len(mask)) < config.start_jitter_fraction)
        count = int(chosen.sum())
        if not count or config.start_jitter_m <= 0.0:
            return
        shape = (count, len(self.followers))
        scale = 1.0
        if config.far_start_fraction > 0.0:
            far = self.rng.random((count, 1)) < config.far_start_fraction
            scale = np.where(far, config.far_start_scale, 1.0)
        radius = scale * config.start_jitter_m * np.sqrt(self.rng.random(shape))
        direction = self.rng.uniform(-np.pi, np.pi, shape)
        offset = np.stack([radius * np.cos(direction), radius * np.sin(direction)], axis=-1)
        if config.start_chained_fraction > 0.0:
            # Drawn only then, so that runs without the option keep their random stream.
            chained = self.rng.random(count) < config.start_chained_fraction
            if config.far_start_fraction > 0.0:
                # Far offsets summed down a chain of four would put its last 120 m off.
                chained &= ~far[:, 0]
            for j, ahead in enumerate(self.followed_column):
                if ahead >= 0:
                    offset[chained, j] += offset[chained, ahead]
        state = self.env.state[chosen][:, self.followers]
        state[..., kinematics.X] += offset[..., 0]
        state[..., kinematics.Y] += offset[..., 1]
        state[..., kinematics.HEADING] += scale * np.radians(config.start_heading_jitter_deg) \
            * self.rng.uniform(-1.0, 1.0, shape)
        state[..., kinematics.SPEED] += scale * config.start_speed_jitter \
            * self.rng.uniform(-1, 1, shape)
        state[..., kinematics.SPEED] = np.clip(state[..., kinematics.SPEED],
                                               self.bounds.speed_min[self.followers],
                                               self.bounds.speed_max[self.followers])
        rows = np.flatnonzero(chosen)
        self.env.state[rows[:, None], self.followers[None, :]] = state
        self.env.previous_state[rows[:, None], self.followers[None, :]] = state

    def _new_slots(self, mask):
        """Draw the slots of the copies in ``mask`` (option ``slot_*``)."""
        config = self.config
        if config.slot_fraction <= 0.0:
            return
        rows = np.flatnonzero(mask)
        self.env.distance[rows] = self.paper_distance
        self.env.angle[rows] = self.paper_angle
        rows = rows[self.rng.random(len(rows)) < config.slot_fraction]
        shape = (len(rows), len(self.followers))
        distance = self.rng.uniform(*config.slot_distance_range, shape)
        angle = self.rng.uniform(*config.slot_angle_deg_range, shape)
        if config.slot_shared_fraction > 0.0:
            # Drawn only then, so that runs without the option keep their random stream.
            shared = self.rng.random(len(rows)) < config.slot_shared_fraction
            distance[shared] = distance[shared, :1]
            angle[shared] = angle[shared, :1]
        self.env.distance[rows] = distance
        self.env.angle[rows] = np.radians(angle)
        if config.slot_start_fraction > 0.0:
            self._start_in_slots(rows[self.rng.random(len(rows)) < config.slot_start_fraction])

    def _start_in_slots(self, rows):
        """Start the followers of the copies ``rows`` in their slots (``slot_start_fraction``)."""
        state = self.env.state[rows]
        for j, vessel in enumerate(self.followers):
            # In topological order, so the vessel ahead is already in its own slot.
            ahead = state[:, self.followed[j]]
            x, y = slot_position(ahead[:, kinematics.X], ahead[:, kinematics.Y],
                                 ahead[:, kinematics.HEADING], self.side[j],
                                 self.env.distance[rows, j], self.env.angle[rows, j])
            state[:, vessel, kinematics.X] = x
            state[:, vessel, kinematics.Y] = y
        self.env.state[rows] = state
        self.env.previous_state[rows] = state

    def _band_goals(self, mask):
        """Redraw the goals of a share of the copies in ``mask`` (option ``goal_band_*``)."""
        config = self.config
        if config.goal_band_fraction <= 0.0:
            return
        rows = np.flatnonzero(mask)
        rows = rows[self.rng.random(len(rows)) < config.goal_band_fraction]
        leader = self.env.state[rows, self.leader]
        distance = self.rng.uniform(*config.goal_band_distance_m, len(rows))
        bearing = (np.radians(self.rng.uniform(*config.goal_band_bearing_deg, len(rows)))
                   * self.rng.choice([-1.0, 1.0], len(rows)))
        direction = leader[:, kinematics.HEADING] + bearing
        x_min, y_min, x_max, y_max = config.area
        self.env.goal[rows, 0] = np.clip(
            leader[:, kinematics.X] + distance * np.cos(direction), x_min, x_max)
        self.env.goal[rows, 1] = np.clip(
            leader[:, kinematics.Y] + distance * np.sin(direction), y_min, y_max)

    def _randomize(self, mask):
        self._new_slots(mask)
        self._jitter(mask)
        self._band_goals(mask)

    def team_reward(self, follower_reward, weight):
        """``(K, F)`` rewards plus ``weight`` x the rewards of each one's own followers."""
        return follower_reward + weight * (follower_reward @ self.followed_by.T)

    def reset(self):
        """Reset every copy; return the observation."""
        self.env.reset()
        self._randomize(np.ones(self.config.num_envs, dtype=bool))
        return self.env.observe()

    def step(self, accel, turn_rate):
        """Step, then re-randomise the starts of the copies that were reset."""
        transition = self.env.step(accel, turn_rate)
        done = transition.terminated | transition.truncated
        if done.any() and (self.config.start_jitter_fraction > 0.0
                           or self.config.slot_fraction > 0.0
                           or self.config.goal_band_fraction > 0.0):
            self._randomize(done)
            transition.observation = self.env.observe()
        return transition


def role_inputs(observation, obs_size, follower_role):
    """Per-role observation batches ``[(B_r, obs_size)] * 3`` (leader zero-padded)."""
    leader = np.zeros((len(observation.leader), obs_size))
    leader[:, :observation.leader.shape[1]] = observation.leader
    out = [leader]
    for role in (LEFT, RIGHT):
        out.append(observation.followers[:, follower_role == role].reshape(-1, obs_size))
    return out


def relative_heading(followers, layout):
    """``wrap(phi_n - phi_m)`` (rad) of every follower, read from its observation."""
    fields = list(layout.fields)
    if 'relative_heading_rad' in fields:
        return followers[..., fields.index('relative_heading_rad')]
    return wrap_angle(followers[..., fields.index('heading_rad')]
                      - followers[..., fields.index('followed_heading_rad')])


def export_actors(actor, config, obs_scale, layouts, limits, out_dir, extra=None):
    """Write ``<role>.pt`` (TorchScript) and ``<role>.json`` for every role.

    Each scripted module maps a raw observation of the role's layout, shape ``(D,)`` or
    ``(B, D)``, to the physical action (``[turn_rate]`` for the leader, ``[accel,
    turn_rate]`` for followers), with the input scaling and the action bounds baked in.
    """
    from usv_policy.actor import ExportedActor, write_metadata

    os.makedirs(out_dir, exist_ok=True)
    bounds = action_scale(limits, config.leader_turn_rate_cap_deg)
    commit = git_commit()
    paths = {}
    for r, role in enumerate(ROLES):
        layout = layouts[r]
        keep = [1] if r == LEADER else [0, 1]
        layers = [m for m in actor.net if isinstance(m, EnsembleLinear)]
        weights = [layer.weight[r].detach().clone() for layer in layers]
        biases = [layer.bias[r, 0].detach().clone() for layer in layers]
        weights[0] = weights[0][:layout.size]
        weights[-1] = weights[-1][:, keep]
        biases[-1] = biases[-1][keep]
        feedforward_index = -1 if r == LEADER else turn_feedforward_index(config, layout)
        module = ExportedActor(weights, biases, obs_scale[r, :layout.size].clone(),
                               bounds[r, keep].clone(), feedforward_index)
        with warnings.catch_warnings():
            # TorchScript is deprecated in torch 2.13 but is the format the nodes load.
            warnings.simplefilter('ignore', DeprecationWarning)
            scripted = torch.jit.script(module)
        path = os.path.join(out_dir, f'{role}.pt')
        scripted.save(path)
        meta = {
            'metadata_version': METADATA_VERSION,
            'role': role,
            'observation_layout': layout.as_dict(),
            'actions': [{'name': n, 'unit': u, 'min': -float(b), 'max': float(b)}
                        for (n, u), b in zip(ACTIONS[role], bounds[r, keep].tolist())],
            'turn_rate_feedforward': (layout.fields[feedforward_index]
                                      if feedforward_index >= 0 else None),
            'vessel_limits': dataclasses.asdict(limits),
            'training_config': dataclasses.asdict(config),
            'seed': config.seed,
            'git_commit': commit,
            'torch_version': torch.__version__,
        }
        meta.update(extra or {})
        write_metadata(os.path.join(out_dir, f'{role}.json'), meta)
        paths[role] = path
    return paths


def turn_feedforward_index(config, layout):
    """Index of the followed vessel's turn rate in ``layout`` (option ``turn_feedforward``).

    Returns -1 with the option off; raises ``ValueError`` if the layout lacks that input.
    """
    if not config.turn_feedforward:
        return -1
    if FEEDFORWARD_FIELD not in layout.fields:
        raise ValueError(f'turn_feedforward needs a follower layout with {FEEDFORWARD_FIELD!r}'
                         f" (e.g. 'relative_rate'); {layout.name!r} has none")
    return layout.fields.index(FEEDFORWARD_FIELD)


def physical_action(normalised, vessel_scale, follower_observation, followers,
                    feedforward_index, turn_rate_max):
    """Normalised actions ``(K, N, 2)`` -> the physical ``[accel, turn_rate]`` stepped.

    ``vessel_scale`` ``(N, 2)`` holds each vessel's bounds; with ``feedforward_index`` >= 0
    (option ``turn_feedforward``) each follower's turn rate gains that entry of its raw
    observation ``follower_observation`` ``(K, F, D)`` (``followers``: their vessel
    indices) and is clipped to ``turn_rate_max``, as the exported module does.
    """
    physical = normalised * vessel_scale
    if feedforward_index >= 0:
        turn = physical[:, followers, 1] + follower_observation[..., feedforward_index]
        physical[:, followers, 1] = np.clip(turn, -turn_rate_max, turn_rate_max)
    return physical


def action_scale(limits, leader_turn_rate_cap_deg=0.0):
    """Physical bound of each normalised action entry, ``(roles, 2)`` = [accel, turn].

    ``leader_turn_rate_cap_deg`` > 0 bounds the leader's turn rate below its vessel limit
    (:attr:`TrainConfig.leader_turn_rate_cap_deg`); 0 keeps the vessel limit.
    """
    vessel_limit_deg = math.degrees(limits.leader_turn_rate_max)
    if not 0.0 <= leader_turn_rate_cap_deg <= vessel_limit_deg:
        raise ValueError(f'leader_turn_rate_cap_deg must be in [0, {vessel_limit_deg:g}] '
                         f'(0: the vessel limit), got {leader_turn_rate_cap_deg}')
    leader_turn = (math.radians(leader_turn_rate_cap_deg) if leader_turn_rate_cap_deg > 0.0
                   else limits.leader_turn_rate_max)
    return torch.tensor([
        [0.0, leader_turn],
        [limits.follower_accel_max, limits.follower_turn_rate_max],
        [limits.follower_accel_max, limits.follower_turn_rate_max],
    ], dtype=torch.float32)


def parse_args(argv=None):
    """Command line: ``--config``, ``--set key=value`` (repeatable), per-field flags."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--config', default='params/training.yaml',
                        help='YAML with TrainConfig fields (default %(default)s)')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='override one field (YAML value), repeatable')
    parser.add_argument('--resume', help='checkpoint to resume from (its config is used)')
    parser.add_argument('--export-only', metavar='CHECKPOINT',
                        help='export the actors of CHECKPOINT to --export-dir and stop')
    for f in dataclasses.fields(TrainConfig):
        if f.type in (int, float, str):
            parser.add_argument('--' + f.name.replace('_', '-'), dest=f.name, default=None,
                                help=f'override {f.name}')
    args = parser.parse_args(argv)
    overrides = list(args.set)
    for f in dataclasses.fields(TrainConfig):
        if getattr(args, f.name, None) is not None:
            overrides.append(f'{f.name}={getattr(args, f.name)}')
    return args, overrides


def main(argv=None):
    """Console entry point (``ros2 run usv_policy train``); returns the exit code.

    A bad option or file is reported in one line (exit code 2); Ctrl-C stops the run and
    points at the newest checkpoint, written every ``checkpoint_every`` steps (exit 130).
    """
    return run_command('train', run, argv)


def run_command(name, run_function, argv):
    """Call ``run_function(argv)``; return 0, 2 with a one-line error, or 130 on Ctrl-C."""
    try:
        run_function(argv)
    except (ValueError, OSError) as error:
        print(f'{name}: error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'{name}: interrupted; continue with --resume checkpoints/<run>/latest.pt',
              file=sys.stderr)
        return 130
    return 0


def run(argv=None):
    """Train the three roles, checkpoint, export; return ``{role: path of <role>.pt}``."""
    args, overrides = parse_args(argv)
    checkpoint = None
    if args.resume or args.export_only:
        checkpoint = torch.load(args.resume or args.export_only, weights_only=False)
        config = TrainConfig(**checkpoint['config'])
        for item in overrides:
            key, _, text = item.partition('=')
            if key not in EXPORT_OPTIONS:
                raise ValueError(f'{key}: a resumed or exported run keeps the config of its '
                                 f'checkpoint; only {list(EXPORT_OPTIONS)} can be set')
            setattr(config, key, yaml.safe_load(text))
    else:
        config = TrainConfig.from_yaml(args.config, overrides)
        requested = config.hidden_matmul
        config.hidden_matmul = resolve_hidden_matmul(requested, cpu_flags())
        if requested != config.hidden_matmul:
            print(f'hidden_matmul {requested}: {config.hidden_matmul} on this CPU', flush=True)
    if not config.run_name:
        config.run_name = f'seed{config.seed}-{time.strftime("%Y%m%d-%H%M%S")}'
    torch.set_num_threads(config.threads)
    rng = seed_everything(config.seed)
    generator = torch.Generator().manual_seed(config.seed)

    # Environment: K copies of the training formation, leader first.
    limits = kinematics.VesselLimits.from_yaml(config.vessels)
    formation = formation_lib.load_formation(config.formation)
    envs = TrainingFormation(config, formation, limits, rng)
    follower_layout = mdp.follower_layout(config.follower_layout)
    layouts = (mdp.LEADER_LAYOUT, follower_layout, follower_layout)
    obs_size = max(layout.size for layout in layouts)
    obs_scale = torch.full((len(ROLES), obs_size), config.obs_scale)
    obs_scale[LEADER, mdp.LEADER_LAYOUT.size:] = 0.0
    scale = action_scale(limits, config.leader_turn_rate_cap_deg)
    mask = (scale > 0).float()[:, None, :]

    # Agents: one actor-critic (and target pair) per role, stacked along the role axis.
    hidden_dtype = HIDDEN_DTYPES[config.hidden_matmul]
    actor = Actor(obs_size, config.hidden, mask, hidden_dtype)
    critic = Critic(obs_size, config.hidden, hidden_dtype)
    actor_target = Actor(obs_size, config.hidden, mask, hidden_dtype)
    critic_target = Critic(obs_size, config.hidden, hidden_dtype)
    actor_target.load_state_dict(actor.state_dict())
    critic_target.load_state_dict(critic.state_dict())
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=config.actor_lr, fused=True)
    critic_optimizer = torch.optim.Adam(critic.parameters(), lr=config.critic_lr, fused=True)
    online = list(actor.parameters()) + list(critic.parameters())
    target = list(actor_target.parameters()) + list(critic_target.parameters())
    exportable = {'online': actor, 'target': actor_target}
    if config.export_actor not in exportable:
        raise ValueError(f'export_actor must be one of {list(exportable)}, got '
                         f'{config.export_actor!r}')
    exported = exportable[config.export_actor]
    unknown = sorted(set(config.frozen_roles) - set(ROLES))
    if unknown:
        raise ValueError(f'frozen_roles: unknown role(s) {unknown}; roles are {list(ROLES)}')
    # A zero loss weight gives a role zero gradients, so Adam (whose moments start at 0)
    # leaves its parameters exactly as they are.
    role_weight = torch.tensor([0.0 if role in config.frozen_roles else 1.0 for role in ROLES])
    feedforward_index = turn_feedforward_index(config, follower_layout)
    if config.angle_weight <= 0.0:
        raise ValueError(f'angle_weight must be > 0, got {config.angle_weight}')
    if config.target_noise < 0.0 or config.target_noise_clip <= 0.0:
        raise ValueError(f'target_noise must be >= 0 and target_noise_clip > 0, got '
                         f'{config.target_noise} and {config.target_noise_clip}')
    if config.policy_delay < 1:
        raise ValueError(f'policy_delay must be >= 1, got {config.policy_delay}')
    if config.n_step < 1:
        raise ValueError(f'n_step must be >= 1, got {config.n_step}')
    if config.team_weight < 0.0:
        raise ValueError(f'team_weight must be >= 0, got {config.team_weight}')
    if config.smoothness_weight < 0.0:
        raise ValueError(f'smoothness_weight must be >= 0, got {config.smoothness_weight}')
    smoothness_weight = config.smoothness_weight * role_weight * torch.tensor(
        [float(index != LEADER) for index in range(len(ROLES))])
    buffer = ReplayBuffer(config.buffer_size, obs_size, config.gamma)
    n_step = [NStepReturns(config.n_step, config.gamma) for _ in ROLES]
    num_vessels = envs.num_vessels
    noise = OrnsteinUhlenbeck((config.num_envs, num_vessels, 2), config.ou_mu,
                              config.ou_theta, config.ou_sigma, rng)

    # The metadata of a curriculum stage names the run it started from. A stage's own
    # checkpoint keeps that record, so resuming or re-exporting it needs only that file
    # (checkpoints written before session 5 lack it and read the source again).
    lineage = {}
    if checkpoint is not None and 'lineage' in checkpoint:
        lineage = checkpoint['lineage']
    elif config.init_from:
        lineage = load_networks(config, (actor, critic, actor_target, critic_target),
                                load=checkpoint is None)
        if checkpoint is None:
            print(f'networks initialised from {config.init_from}', flush=True)

    start_step, episodes, elapsed_before = 0, [], 0.0
    if checkpoint is not None:
        for module, key in ((actor, 'actor'), (critic, 'critic'), (actor_target, 'actor_target'),
                            (critic_target, 'critic_target'), (actor_optimizer, 'actor_opt'),
                            (critic_optimizer, 'critic_opt'), (buffer, 'buffer')):
            module.load_state_dict(checkpoint[key])
        if args.export_only:
            paths = export_actors(exported, config, obs_scale, layouts, limits, config.export_dir,
                                  {'exported_from_step': checkpoint['step'],
                                   **run_facts(checkpoint['elapsed'], checkpoint['episodes'],
                                               lineage)})
            print(f'exported {", ".join(paths.values())}', flush=True)
            return paths
        start_step, episodes = checkpoint['step'], checkpoint['episodes']
        elapsed_before = checkpoint['elapsed']
        rng.bit_generator.state = checkpoint['numpy_rng']
        generator.set_state(checkpoint['torch_rng'])
        torch.set_rng_state(checkpoint['torch_global_rng'])
        # In-flight episodes are not stored; the resumed run starts fresh episodes.
        envs.env.reset(seed=int(rng.integers(2**31)))
        print(f'resumed {args.resume} at step {start_step}', flush=True)

    run_dir = os.path.join(config.checkpoint_dir, config.run_name)
    os.makedirs(run_dir, exist_ok=True)
    print(f'run {config.run_name}: {config.num_envs} envs x {config.total_steps} steps, '
          f'{config.updates_per_step} updates/step, layout {config.follower_layout}',
          flush=True)

    def save_checkpoint(step, elapsed):
        state = {
            'config': dataclasses.asdict(config), 'step': step, 'episodes': episodes,
            'elapsed': elapsed, 'actor': actor.state_dict(), 'critic': critic.state_dict(),
            'actor_target': actor_target.state_dict(),
            'critic_target': critic_target.state_dict(),
            'actor_opt': actor_optimizer.state_dict(),
            'critic_opt': critic_optimizer.state_dict(), 'buffer': buffer.state_dict(),
            'numpy_rng': rng.bit_generator.state, 'torch_rng': generator.get_state(),
            'torch_global_rng': torch.get_rng_state(), 'lineage': lineage,
        }
        tmp = os.path.join(run_dir, 'latest.pt.tmp')
        torch.save(state, tmp)
        os.replace(tmp, os.path.join(run_dir, 'latest.pt'))

    def store(role, obs, action, reward, next_obs, terminated, done):
        """Put one role's transitions of this sample into its memory (option ``n_step``)."""
        batch = n_step[role].add(obs, action, reward, next_obs, terminated, done)
        if batch is not None:
            buffer.add(role, *batch)

    # Per-copy episode accumulators for the Fig. 10 statistics.
    num_followers = len(envs.followers)
    ret_leader = np.zeros(config.num_envs)
    ret_follower = np.zeros((config.num_envs, num_followers))
    err_distance = np.zeros((config.num_envs, num_followers))
    err_angle = np.zeros((config.num_envs, num_followers))

    observation = envs.reset() if checkpoint is None else envs.env.observe()
    follower_role = envs.follower_role
    start_time = time.monotonic()
    last_log = start_time
    updates = 0
    for step in range(start_step, config.total_steps):
        progress = step / config.total_steps
        sigma_scale = 1.0 + (config.noise_final - 1.0) * progress
        lr_scale = 1.0 + (config.lr_final - 1.0) * progress
        for group, base in ((actor_optimizer, config.actor_lr),
                            (critic_optimizer, config.critic_lr)):
            for param_group in group.param_groups:
                param_group['lr'] = base * lr_scale

        # Act: each vessel from its own observation, plus OU exploration noise.
        inputs = role_inputs(observation, obs_size, follower_role)
        with torch.no_grad():
            actions = [
                (torch.tanh(actor_forward_role(actor, r, torch.as_tensor(x, dtype=torch.float32)
                                               * obs_scale[r])) * mask[r]).numpy()
                for r, x in enumerate(inputs)]
        normalised = np.empty((config.num_envs, num_vessels, 2))
        normalised[:, 0] = actions[LEADER]
        for role in (LEFT, RIGHT):
            columns = envs.followers[follower_role == role]
            normalised[:, columns] = actions[role].reshape(config.num_envs, len(columns), 2)
        normalised = np.clip(normalised + noise(sigma_scale), -1.0, 1.0)
        normalised[:, 0, 0] = 0.0
        vessel_scale = np.concatenate([scale[LEADER].numpy()[None],
                                       scale[follower_role].numpy()])
        physical = physical_action(normalised, vessel_scale, observation.followers,
                                   envs.followers, feedforward_index,
                                   limits.follower_turn_rate_max)
        transition = envs.step(physical[..., 0], physical[..., 1])

        # Store: bootstrap from final_observation; only a reached goal stops the return.
        final_inputs = role_inputs(transition.final_observation, obs_size, follower_role)
        terminated = transition.terminated
        done = transition.terminated | transition.truncated
        store(LEADER, inputs[LEADER], normalised[:, 0], transition.leader_reward
              * config.reward_scale, final_inputs[LEADER], terminated, done)
        follower_reward = transition.follower_reward
        if config.team_weight:
            follower_reward = envs.team_reward(follower_reward, config.team_weight)
        if config.heading_weight:
            follower_reward = follower_reward - config.heading_weight * np.abs(
                relative_heading(transition.final_observation.followers, follower_layout))
        for role in (LEFT, RIGHT):
            chosen = follower_role == role
            columns = envs.followers[chosen]
            store(role, inputs[role], normalised[:, columns].reshape(-1, 2),
                  follower_reward[:, chosen].reshape(-1) * config.reward_scale,
                  final_inputs[role], np.repeat(terminated, len(columns)),
                  np.repeat(done, len(columns)))
        observation = transition.observation

        # Episode statistics (Fig. 10).
        ret_leader += transition.leader_reward
        ret_follower += transition.follower_reward
        err_distance += np.abs(transition.distance_error)
        err_angle += np.abs(transition.angle_error)
        if done.any():
            for k in np.flatnonzero(done):
                n = transition.episode_steps[k]
                episodes.append([float(n), float(terminated[k]), ret_leader[k],
                                 *ret_follower[k], *(err_distance[k] / n),
                                 *np.degrees(err_angle[k] / n)])
            ret_leader[done] = 0.0
            ret_follower[done] = 0.0
            err_distance[done] = 0.0
            err_angle[done] = 0.0
            noise.reset(done)

        # Learn: fused DDPG updates of all three roles (critics; actors and targets every
        # policy_delay-th).
        if buffer.size.min() >= max(config.learning_starts, config.batch_size):
            for _ in range(config.updates_per_step):
                obs, act, rew, next_obs, term, discount = buffer.sample(config.batch_size,
                                                                        generator)
                obs = obs * obs_scale[:, None]
                next_obs = next_obs * obs_scale[:, None]
                with torch.no_grad():
                    next_action = actor_target(next_obs)
                    if config.target_noise:
                        smoothing = (torch.randn(next_action.shape, generator=generator)
                                     * config.target_noise).clamp(-config.target_noise_clip,
                                                                  config.target_noise_clip)
                        next_action = (next_action + smoothing).clamp(-1.0, 1.0) * mask
                    next_q = critic_target(next_obs, next_action)
                    q_target = rew + discount * (1.0 - term) * next_q
                critic_loss = ((critic(obs, act) - q_target).pow(2).mean(dim=(1, 2))
                               * role_weight).sum()
                critic_optimizer.zero_grad(set_to_none=True)
                critic_loss.backward()
                critic_optimizer.step()
                updates += 1
                if updates % config.policy_delay:
                    continue
                policy_action = actor(obs)
                actor_loss = -(critic(obs, policy_action).mean(dim=(1, 2)) * role_weight).sum()
                if config.smoothness_weight:
                    change = (policy_action - actor(next_obs)).pow(2).sum(dim=2).mean(dim=1)
                    actor_loss = actor_loss + (change * smoothness_weight).sum()
                actor_optimizer.zero_grad(set_to_none=True)
                actor_loss.backward()
                actor_optimizer.step()
                with torch.no_grad():
                    torch._foreach_lerp_(target, online, config.tau)

        now = time.monotonic()
        if now - last_log >= config.log_every_s or step == config.total_steps - 1:
            last_log = now
            print_progress(step + 1, config, episodes, now - start_time + elapsed_before,
                           (now - start_time) / max(step + 1 - start_step, 1), updates,
                           num_followers)
        if (step + 1) % config.checkpoint_every == 0:
            save_checkpoint(step + 1, now - start_time + elapsed_before)

    wall = time.monotonic() - start_time + elapsed_before
    save_checkpoint(config.total_steps, wall)
    np.save(os.path.join(run_dir, 'episodes.npy'), np.array(episodes))
    paths = export_actors(exported, config, obs_scale, layouts, limits,
                          config.export_dir, run_facts(wall, episodes, lineage))
    print(f'done in {wall:.0f} s; exported {", ".join(paths.values())}', flush=True)
    return paths


def run_facts(wall, episodes, lineage):
    """Return what a run adds to its export: wall time, episodes and, for a stage, lineage."""
    facts = {'training_wall_time_s': round(wall, 1), 'episodes': len(episodes)}
    if lineage:
        facts['initialised_from'] = lineage
    return facts


def load_networks(config, networks, load=True):
    """Load ``(actor, critic, actor_target, critic_target)`` from ``config.init_from``.

    Returns the source run's name, seed, steps, wall time and config (for the metadata);
    with ``load`` False (a resumed stage) the networks are left alone. With
    ``config.widen_inputs`` a source trained on a prefix of this run's follower layout is
    widened by :func:`widen_first_layer`.

    Raises:
        ValueError: naming the checkpoint and the field when its networks were trained on
            another observation layout, input gain or network size than ``config``.
    """
    try:
        source = torch.load(config.init_from, weights_only=False)
    except (OSError, RuntimeError, EOFError) as error:
        raise ValueError(f'init_from {config.init_from!r}: cannot load ({error})') from None
    old_fields = mdp.follower_layout(source['config']['follower_layout']).fields
    new_fields = mdp.follower_layout(config.follower_layout).fields
    widened = (config.widen_inputs and len(old_fields) < len(new_fields)
               and new_fields[:len(old_fields)] == old_fields)
    for key in ('follower_layout', 'obs_scale', 'hidden', 'vessels'):
        if key == 'follower_layout' and widened:
            continue
        if source['config'][key] != getattr(config, key):
            raise ValueError(f'init_from {config.init_from!r}: trained with {key} = '
                             f'{source["config"][key]!r}, this run has {getattr(config, key)!r}'
                             + (' (widen_inputs needs a layout whose fields start with the '
                                "source's)" if key == 'follower_layout' else ''))
    if load:
        for module, key in zip(networks, ('actor', 'critic', 'actor_target',
                                          'critic_target')):
            state = source[key]
            if widened:
                state = widen_first_layer(state, len(old_fields), len(new_fields))
            module.load_state_dict(state)
    return {'checkpoint': config.init_from, 'run_name': source['config']['run_name'],
            'seed': source['config']['seed'], 'step': source['step'],
            'training_wall_time_s': round(source['elapsed'], 1), 'config': source['config'],
            **({'widened_inputs': list(new_fields[len(old_fields):])} if widened else {})}


def widen_first_layer(state, old_size, new_size):
    """Copy of an actor's or critic's ``state`` with zero input rows for the added fields.

    The observation occupies the first ``old_size`` inputs of the first layer (the critic's
    action follows it), so ``new_size - old_size`` zero rows go in after them: the widened
    network's output does not depend on the new inputs until training moves those weights.
    """
    state = dict(state)
    weight = state['net.0.weight']
    zeros = weight.new_zeros(weight.shape[0], new_size - old_size, weight.shape[2])
    state['net.0.weight'] = torch.cat([weight[:, :old_size], zeros, weight[:, old_size:]],
                                      dim=1)
    return state


def actor_forward_role(actor, role, x):
    """Run only member ``role`` of the ensemble actor on ``x`` ``(batch, obs_size)``."""
    for module in actor.net:
        if isinstance(module, EnsembleLinear):
            x = torch.addmm(module.bias[role], x, module.weight[role])
        else:
            x = module(x)
    return x


def print_progress(step, config, episodes, elapsed, per_step, updates, num_followers):
    """One progress line: episodes, returns, errors, elapsed and remaining time."""
    remaining = per_step * (config.total_steps - step)
    line = (f'step {step}/{config.total_steps} upd {updates} ep {len(episodes)} '
            f'elapsed {elapsed:.0f}s eta {remaining:.0f}s')
    if episodes:
        recent = np.array(episodes[-max(config.num_envs, 20):])
        f = num_followers
        line += (f' | len {recent[:, 0].mean():.0f} reach {recent[:, 1].mean():.2f}'
                 f' R0 {recent[:, 2].mean():.1f}'
                 f' Rf {recent[:, 3:3 + f].mean():.1f}'
                 f' derr {recent[:, 3 + f:3 + 2 * f].mean():.2f}m'
                 f' aerr {recent[:, 3 + 2 * f:3 + 3 * f].mean():.2f}deg')
    print(line, flush=True)


if __name__ == '__main__':
    sys.exit(main())
