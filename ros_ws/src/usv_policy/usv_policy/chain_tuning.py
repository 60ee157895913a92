"""Chain tuning: the followers' DDPG actors fine-tuned by gradients through eq. (1).

DDPG (:mod:`usv_policy.train`) gives every follower its own reward of eq. (24), so no
follower learns what its heading swings cost the vessels behind it, whose slots its heading
sets; the errors then grow rank by rank down a chain (``models/TRAINING.md``, "Where the
misses come from"). The kinematics of eq. (1) are known and differentiable, so this stage,
a named departure from the paper run after the DDPG stages, rolls whole formations out with
the followers' actors in the loop and descends the gradient of the bar's errors, summed over
every follower of the formation and every sample of the rollout, through the rollout itself
(an analytic policy gradient by backpropagation through time)::

    ros2 run usv_policy chain_tune                          # params/chain_tuning.yaml
    ros2 run usv_policy chain_tune --set init_from=output/stage3 --set export_dir=models
    ros2 run usv_policy chain_tune --resume checkpoints/<run>/latest.pt

It starts from an exported actor set (``init_from``, a directory of ``<role>.pt`` and
``<role>.json`` as :mod:`usv_policy.train` writes it), changes only the left and right
actors, copies the leader's files unchanged, and exports the same TorchScript format with
the source metadata plus a ``chain_tuning`` record. Episodes are drawn by the trainer's own
:class:`usv_policy.train.TrainingFormation` (random goals, slots and start offsets); the
rollout re-states eq. (1) and the follower observations in torch, and
``tests/policy/test_chain_tuning.py`` holds them equal to the core's numpy functions and a
torch rollout equal to :func:`usv_policy.rollout.run_formation`.
"""

import argparse
import dataclasses
from dataclasses import dataclass, field
import datetime
import json
import math
import os
import shutil
import signal
import sys
import tempfile
import time
import types
import warnings

import numpy as np
import torch
from usv_formation import formation as formation_lib, kinematics, mdp, metrics
from usv_formation.formation import LEFT
from usv_policy.actor import (EASE_OUT_FIELD, ExportedActor, load_actor, PlanningActor,
                              PlanPredictor, split_state_dict, write_metadata)
from usv_policy.evaluate import model_follower_layout
from usv_policy.train import (git_commit, load_config, run_command, seed_everything,
                              TrainingFormation)

FOLLOWER_ROLES = ('left', 'right')
# What --resume may change of a checkpoint's config: where to export.
EXPORT_OPTIONS = ('export_dir',)
# Seconds a worker waits for the others at a collective before it gives up.
WORKER_TIMEOUT_S = 300


def _is_range(value, lowest, highest):
    """Whether ``value`` is two numbers ``[low, high]``, ``lowest <= low <= high <= highest``."""
    return (isinstance(value, (list, tuple)) and len(value) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            and lowest <= value[0] <= value[1] <= highest)


@dataclass
class ChainTuningConfig:
    """Every chain-tuning parameter; ``params/chain_tuning.yaml`` holds the values we ship.

    Source and output:
        init_from: directory of the exported actor set to start from.
        export_dir: directory the tuned set is written to.
        follower_layout: the tuned followers' observation layout; ``''`` keeps the source's.
            A layout whose fields extend the source's (``'relative'`` ->
            ``'relative_plan'``) widens the actors' first layer with zero weights
            (:func:`trainable_actor`), the added inputs scaled by ``added_input_scale``
            (the slot's distance and angle by :data:`SLOT_INPUT_SCALES` instead). A layout
            that observes the followed vessel's plan (``'relative_plan_slot_followed_plan'``)
            also trains a :class:`usv_policy.actor.PlanPredictor` per role (``plan_hidden``
            units in each of its two hidden layers), by its own Adam at ``plan_lr`` on
            :meth:`ChainRollout.plan_loss`, and exports it in the follower files (``plan``);
            it goes on from the source's where the source files have one.
        slot_input_gain: a factor on the input gains of the slot's distance and angle,
            with their weights divided by it, so that the source's function is kept and
            only the rate at which the actors learn to respond to the slot changes (1: off).
        leader_ease_out_s: the ease-out time (s) of the leader's turns
            (:func:`usv_formation.mdp.ease_out_of_turn`) in the rollouts, written into the
            exported ``leader.json`` (``ease_out_s``) so that the nodes and the evaluator
            run the leader the followers were tuned behind; the source leader's own value is
            replaced. 0: the paper's leader, which stops turning within a sample.

    Episodes (the names and meanings of :class:`usv_policy.train.TrainConfig`'s fields):
        formation, vessels: the formation rolled out and the vessel limits.
        alternate_formations: more formations rolled out in turn with ``formation``:
            iteration ``i`` rolls out the ``i mod n``-th of ``[formation, *these]``, each
            formation's episodes drawn by its own env, so that Adam's running averages mix
            the gradients of several topologies (``[]``: ``formation`` alone).
        num_envs: episodes rolled out together for one gradient step.
        max_steps: samples per rollout; a copy whose leader reaches its goal stops counting.
        goal_tolerance, area: arrival radius (m) and the goal area.
        slot_fraction, slot_distance_range, slot_angle_deg_range: a fraction of the
            episodes gives every follower a required distance (m) and angle (deg) drawn
            uniformly from these ranges.
        slot_shared_fraction: a fraction of those episodes gives all its followers one
            drawn slot, as a formation file does; the others draw one per follower
            (session 47: 0.5 scored as 0 on two seeds, the three feasible misses outside).
        slot_start_fraction: a fraction of those episodes starts each follower in its drawn
            slot, rank by rank from the leader, before the start jitter; the others start
            from the formation's start positions, off the drawn slots.
        start_jitter_fraction, start_jitter_m, start_heading_jitter_deg,
            start_speed_jitter: a fraction of the episodes moves every follower's start
            within this radius, heading and speed.
        far_start_fraction, far_start_scale: a fraction of those episodes multiplies all
            three by ``far_start_scale``.
        start_chained_fraction: a fraction of those episodes that are not far ones moves
            each follower by the offset of the vessel it follows as well as by its own, so
            that a whole chain can start off with its first rank (session 48: 0.5 scored
            as 0 on two seeds).
        goal_band_fraction, goal_band_distance_m, goal_band_bearing_deg: a fraction of the
            episodes puts the leader's goal at a distance and a bearing off its start
            heading (either side) drawn from these ranges: a short run after a long turn.
        hard_replay_fraction, hard_replay_capacity: that share of each batch's episodes
            is replayed from the last ``hard_replay_capacity`` drawn episodes of the same
            formation in which a follower whose slot passes the steady-turn check ended
            outside the bar (:class:`HardEpisodes`), as prioritised level replay does
            (Jiang et al. 2021, "Prioritized level replay"); 0: off, every episode drawn
            (session 48: 0.25 scored as 0 on two seeds, with higher mean errors).

    Objective and optimiser:
        distance_scale_m, angle_scale_deg: the bar's two errors are counted in these units
            (1 m and 2 deg: the bar itself).
        objective: ``'bar'`` scores every follower as the bar does, by its mean errors over
            the second half of its copy's run; ``'samples'`` averages the errors of every
            sample from ``loss_start`` on. See :func:`chain_loss`.
        bar_window_start: with ``'bar'``, the share of each copy's run before the window of
            the follower's mean errors begins: 0.5 is the bar's own second half; less asks
            the followers to settle sooner than the bar does (session 45: 0.4 put fewer
            followers inside on the formations not tuned on, on two seeds).
        loss_start: the first sample counted by ``'samples'``; the ones before are the
            start transient, which the bar does not score either.
        bar_count_weight, bar_count_width: with ``'bar'`` and a weight > 0, each follower
            also counts ``bar_count_weight`` times a smooth count of its being outside the
            bar (:func:`soft_outside`, its mean errors in the units above, 1 the bar's edge
            when they are the bar's), whose gradient lies within about ``bar_count_width``
            of that edge: it pushes the followers near the edge, not those far outside,
            which the squares already weigh most.
        outlier_cap: with ``'bar'`` and a cap > 0, a follower's mean error beyond the cap
            (in bar units) counts linearly instead of squared (Huber's loss), so that one
            follower far off, say in a copy that starts tangled, cannot steer a whole step;
            0 squares every error. A cap or a count weight > 0 with ``'samples'``, which
            would ignore them, is refused.
        infeasible_slot_weight: the weight in the loss of a follower whose slot in its
            episode fails the steady-turn check
            (:meth:`usv_formation.formation.Topology.slots_within_limits`: no controller
            holds it through a long turn at the leader's limit); 1 counts it as any other,
            0 leaves its errors out (the vessels behind it still count). Random slots on
            same-side chains of three fail it in nearly every episode that draws them.
        infeasible_slot_angle_share: the share of ``infeasible_slot_weight`` that such a
            follower's angle error gets: 1 weighs its two errors alike; 0 with a weight of 1
            counts only its distance error, so that it keeps its distance behind the vessel
            it follows while its angle lags as the turn forces it to.
        separation_m, separation_weight: with ``separation_m`` > 0, the loss adds
            ``separation_weight`` times the mean over samples of
            ``sum over vessel pairs of relu(1 - distance / separation_m)^2``; 0 turns it
            off. The bar's errors alone reward a follower for closing on its slot at any
            cost to the vessels around it.
        iterations, lr, grad_clip: Adam steps, its initial learning rate (cosine decay to
            zero over the iterations) and the gradient-norm clip.
        state_grad_clip: with a value > 0, the gradient of the loss with respect to each
            rollout's state at each sample is scaled to at most this norm on its way back
            through time (:class:`ChainRollout`); 0: off. In a quarter of the rollouts the
            closed loop amplifies it to 1e9-1e11 (the median is 0.1), so ``grad_clip``
            alone leaves a step pointing where one rollout's instability points.
        chain_gradient_scale: the factor on the gradient that flows from a follower's
            observation and errors into the vessel it follows (:func:`scale_gradient`;
            the rollout's values are the same for every factor). 1: the whole chain's
            gradient, with which the ranks ahead learn to give up some of their own score for
            the ranks behind them, though a deployed follower cannot tell whether any vessel
            follows it; 0: each follower serves its own score on the path the vessel ahead
            takes, as the bound rank by rank does (``benchmarks/open_loop_bound.py``).

    Selection:
        validation_envs, validation_seed, validate_every: a fixed batch of
            ``validation_envs`` episodes, drawn once with ``validation_seed`` (the same for
            every run seed, so runs compare), is scored with the loss before the first
            step and every ``validate_every`` iterations, and the followers of the lowest
            score are exported instead of the last iteration's (``0``: off, the default).
            Gradients through closed-loop rollouts of 90 samples make the stage chaotic:
            runs that differ in the order of floating-point operations only end far apart.
            The batch is of the training formation, and in session 12 its best iteration
            did not predict the bar's formations (``models/TRAINING.md``).
        weight_average_start, weight_average_every: with ``weight_average_start`` > 0, the
            exported followers (and their plan predictors) are the mean of their weights
            after every ``weight_average_every``-th iteration from that one on
            (:class:`WeightAverage`), instead of the last iteration's; 0: off. It is the
            remedy of stochastic weight averaging for a descent that still wanders at its
            end (Izmailov et al. 2018, "Averaging weights leads to wider optima and better
            generalization"); here the mean of the last 19 iterates moved 0-2 followers on
            three seeds (``models/TRAINING.md``, session 35).

    Bookkeeping: ``seed`` (python, numpy and torch; the episodes), ``run_name``,
    ``checkpoint_dir`` and ``checkpoint_every`` (iterations), ``log_every_s`` (progress
    lines), ``threads`` (torch threads per process; 1 keeps a run deterministic on this
    machine) and ``workers``: processes that share each step's rollouts, every one rolling
    out its part of the same ``num_envs`` episodes and all summing their gradients
    (:class:`WorkerGroup`), so that a step descends the same loss on one core or on several.
    """

    seed: int = 3
    init_from: str = 'output/stage3'
    export_dir: str = 'models'
    follower_layout: str = ''
    added_input_scale: float = 10.0
    slot_input_gain: float = 1.0
    leader_ease_out_s: float = 0.0
    formation: str = 'params/formations/training_deep.yaml'
    alternate_formations: list = field(default_factory=list)
    vessels: str = 'params/vessels.yaml'
    num_envs: int = 32
    max_steps: int = 90
    goal_tolerance: float = 5.0
    area: list = field(default_factory=lambda: [0.0, 0.0, 500.0, 500.0])
    slot_fraction: float = 0.5
    slot_distance_range: list = field(default_factory=lambda: [28.0, 42.0])
    slot_angle_deg_range: list = field(default_factory=lambda: [120.0, 155.0])
    slot_shared_fraction: float = 0.0
    slot_start_fraction: float = 0.0
    start_jitter_fraction: float = 1.0
    start_jitter_m: float = 10.0
    start_heading_jitter_deg: float = 15.0
    start_speed_jitter: float = 0.0
    far_start_fraction: float = 0.0
    far_start_scale: float = 1.0
    start_chained_fraction: float = 0.0
    goal_band_fraction: float = 0.0
    goal_band_distance_m: list = field(default_factory=lambda: [180.0, 260.0])
    goal_band_bearing_deg: list = field(default_factory=lambda: [60.0, 120.0])
    hard_replay_fraction: float = 0.0
    hard_replay_capacity: int = 256
    distance_scale_m: float = 1.0
    angle_scale_deg: float = 2.0
    objective: str = 'bar'
    bar_window_start: float = 0.5
    loss_start: int = 10
    outlier_cap: float = 0.0
    bar_count_weight: float = 0.0
    bar_count_width: float = 0.25
    infeasible_slot_weight: float = 1.0
    infeasible_slot_angle_share: float = 1.0
    separation_m: float = 0.0
    separation_weight: float = 1.0
    iterations: int = 600
    lr: float = 3.0e-5
    grad_clip: float = 1.0
    state_grad_clip: float = 0.0
    chain_gradient_scale: float = 1.0
    plan_lr: float = 1.0e-3
    plan_hidden: int = 128
    validation_envs: int = 0
    validation_seed: int = 0
    validate_every: int = 50
    weight_average_start: int = 0
    weight_average_every: int = 25
    run_name: str = ''
    checkpoint_dir: str = 'checkpoints'
    checkpoint_every: int = 100
    log_every_s: float = 30.0
    threads: int = 1
    workers: int = 1

    @classmethod
    def from_yaml(cls, path, overrides=()):
        """Load ``path`` and apply ``key=value`` overrides (values parsed as YAML)."""
        config = load_config(cls, path, overrides)
        config.validate()
        return config

    def validate(self):
        """Raise ``ValueError`` naming the first option out of its range."""
        checks = (
            ('num_envs', self.num_envs >= 1, '>= 1'),
            ('max_steps', self.max_steps >= 1, '>= 1'),
            ('loss_start', 0 <= self.loss_start < self.max_steps, 'in [0, max_steps)'),
            ('iterations', self.iterations >= 1, '>= 1'),
            ('lr', self.lr > 0.0, '> 0'),
            ('grad_clip', self.grad_clip > 0.0, '> 0'),
            ('distance_scale_m', self.distance_scale_m > 0.0, '> 0'),
            ('angle_scale_deg', self.angle_scale_deg > 0.0, '> 0'),
            ('slot_fraction', 0.0 <= self.slot_fraction <= 1.0, 'in [0, 1]'),
            ('slot_start_fraction', 0.0 <= self.slot_start_fraction <= 1.0, 'in [0, 1]'),
            ('start_jitter_fraction', 0.0 <= self.start_jitter_fraction <= 1.0, 'in [0, 1]'),
            ('far_start_fraction', 0.0 <= self.far_start_fraction <= 1.0, 'in [0, 1]'),
            ('far_start_scale', self.far_start_scale >= 1.0, '>= 1'),
            ('start_chained_fraction', 0.0 <= self.start_chained_fraction <= 1.0,
             'in [0, 1]'),
            ('goal_band_fraction', 0.0 <= self.goal_band_fraction <= 1.0, 'in [0, 1]'),
            ('goal_band_distance_m', _is_range(self.goal_band_distance_m, 0.0, math.inf),
             '[low, high] with 0 <= low <= high'),
            ('goal_band_bearing_deg', _is_range(self.goal_band_bearing_deg, 0.0, 180.0),
             '[low, high] with 0 <= low <= high <= 180'),
            ('hard_replay_fraction', 0.0 <= self.hard_replay_fraction < 1.0, 'in [0, 1)'),
            ('hard_replay_capacity', self.hard_replay_capacity >= 1, '>= 1'),
            ('checkpoint_every', self.checkpoint_every >= 1, '>= 1'),
            ('threads', self.threads >= 1, '>= 1'),
            ('workers', 1 <= self.workers <= self.num_envs, 'in [1, num_envs]'),
            ('separation_m', self.separation_m >= 0.0, '>= 0'),
            ('separation_weight', self.separation_weight >= 0.0, '>= 0'),
            ('outlier_cap', self.outlier_cap >= 0.0, '>= 0'),
            ('outlier_cap', self.outlier_cap == 0.0 or self.objective == 'bar',
             "0 unless objective is 'bar'"),
            ('bar_count_weight', self.bar_count_weight >= 0.0, '>= 0'),
            ('bar_count_weight', self.bar_count_weight == 0.0 or self.objective == 'bar',
             "0 unless objective is 'bar'"),
            ('bar_count_width', self.bar_count_width > 0.0, '> 0'),
            ('bar_window_start', 0.0 <= self.bar_window_start < 1.0, 'in [0, 1)'),
            ('bar_window_start', self.bar_window_start == 0.5 or self.objective == 'bar',
             "0.5 unless objective is 'bar'"),
            ('infeasible_slot_weight', 0.0 <= self.infeasible_slot_weight <= 1.0, 'in [0, 1]'),
            ('infeasible_slot_angle_share', 0.0 <= self.infeasible_slot_angle_share <= 1.0,
             'in [0, 1]'),
            ('state_grad_clip', self.state_grad_clip >= 0.0, '>= 0'),
            ('chain_gradient_scale', 0.0 <= self.chain_gradient_scale <= 1.0, 'in [0, 1]'),
            ('objective', self.objective in ('samples', 'bar'), "'samples' or 'bar'"),
            ('follower_layout', not self.follower_layout
             or self.follower_layout in mdp.FOLLOWER_LAYOUTS,
             f"'' or one of {sorted(mdp.FOLLOWER_LAYOUTS)}"),
            ('added_input_scale', self.added_input_scale > 0.0, '> 0'),
            ('slot_input_gain', self.slot_input_gain > 0.0, '> 0'),
            ('leader_ease_out_s', 0.0 <= self.leader_ease_out_s < math.inf, 'finite and >= 0'),
            ('plan_lr', self.plan_lr > 0.0, '> 0'),
            ('plan_hidden', self.plan_hidden >= 1, '>= 1'),
            ('validation_envs', self.validation_envs >= 0, '>= 0'),
            ('validate_every', self.validate_every >= 1, '>= 1'),
            ('weight_average_start', 0 <= self.weight_average_start <= self.iterations,
             'in [0, iterations]'),
            ('weight_average_every', self.weight_average_every >= 1, '>= 1'),
            ('weight_average_every', not self.weight_average_start
             or self.iterations - self.iterations % max(self.weight_average_every, 1)
             >= self.weight_average_start,
             'a divisor of an iteration in [weight_average_start, iterations]'),
            ('weight_average_start', not (self.weight_average_start and self.validation_envs),
             '0 with validation_envs > 0 (each chooses the exported followers)'),
        )
        for name, ok, wanted in checks:
            if not ok:
                raise ValueError(f'chain tuning option {name} must be {wanted}, got '
                                 f'{getattr(self, name)!r}')


def wrap_angle(angle):
    """:func:`usv_formation.angles.wrap_angle` in torch: to (-pi, pi], differentiable."""
    return math.pi - torch.remainder(math.pi - angle, 2.0 * math.pi)


def step(state, accel, turn_rate, bounds, sample_time):
    """:func:`usv_formation.kinematics.step` (eq. 1) in torch, ``bounds`` as tensors."""
    fields = state_fields(state)
    accel = torch.clamp(accel, -bounds.accel_max, bounds.accel_max)
    turn_rate = torch.clamp(turn_rate, -bounds.turn_rate_max, bounds.turn_rate_max)
    speed = torch.clamp(fields.speed + accel * sample_time, bounds.speed_min, bounds.speed_max)
    heading = wrap_angle(fields.heading + turn_rate * sample_time)
    return torch.stack([fields.x + speed * sample_time * torch.cos(heading),
                        fields.y + speed * sample_time * torch.sin(heading),
                        speed, heading], dim=-1)


def state_fields(state):
    """Return ``state`` ``(..., 4)``'s x, y, speed and heading, each ``(...)``, by name.

    One ``unbind``: four index ops would be four nodes of an autograd graph at every
    sample, each with its own backward.
    """
    fields = state.unbind(-1)
    return types.SimpleNamespace(**{name: fields[index] for name, index in (
        ('x', kinematics.X), ('y', kinematics.Y), ('speed', kinematics.SPEED),
        ('heading', kinematics.HEADING))})


def scale_gradient(value, scale):
    """Return ``value`` itself, whose gradient is ``scale`` times its own on the way back."""
    if scale == 1.0:
        return value
    return value.detach() + scale * (value - value.detach())


def follower_errors(state_n, state_m, side, distance_req, angle_req):
    """:func:`usv_formation.mdp.follower_errors` in torch: ``(distance_error, angle_error)``."""
    return field_errors(state_fields(state_n), state_fields(state_m), side, distance_req,
                        angle_req)


def field_errors(n, m, side, distance_req, angle_req):
    """:func:`follower_errors` of the :func:`state_fields` ``n`` and ``m`` of two states."""
    dx, dy = n.x - m.x, n.y - m.y
    angle = wrap_angle(side * (torch.atan2(dy, dx) - m.heading))
    return torch.hypot(dx, dy) - distance_req, wrap_angle(angle - angle_req)


def follower_observation(state_n, state_m, side, distance_req, angle_req, formation_speed,
                         layout, state_m_previous, sample_time, leader_plan=None,
                         followed_own_plan=None):
    """:func:`usv_formation.mdp.follower_observation` in torch, for every layout.

    ``followed_own_plan`` ``(..., F, PLAN_HORIZON)``: the followed vessels' turn commands from
    this sample on (layouts that observe them).

    ``state_m_previous`` is the followed vessels' state one sample earlier (the start state
    itself at the first sample, which reads as no turn, as the batched env does);
    ``leader_plan`` ``(..., PLAN_HORIZON)`` broadcasts against the followers.
    """
    layout = mdp.follower_layout(layout)
    n, m = state_fields(state_n), state_fields(state_m)
    distance_error, angle_error = field_errors(n, m, side, distance_req, angle_req)
    columns = [distance_error / distance_req, angle_error,
               (n.speed - formation_speed) / formation_speed]
    if layout.name == 'paper':
        columns += [n.heading, (m.speed - formation_speed) / formation_speed, m.heading]
    else:
        bearing = m.heading + side * angle_req
        offset_x = m.x + distance_req * torch.cos(bearing) - n.x
        offset_y = m.y + distance_req * torch.sin(bearing) - n.y
        cos_n, sin_n = torch.cos(n.heading), torch.sin(n.heading)
        columns += [wrap_angle(n.heading - m.heading),
                    (m.speed - formation_speed) / formation_speed,
                    (cos_n * offset_x + sin_n * offset_y) / distance_req,
                    (-sin_n * offset_x + cos_n * offset_y) / distance_req]
    if layout.uses_previous:
        columns.append(wrap_angle(m.heading - state_m_previous[..., kinematics.HEADING])
                       / sample_time)
    # Fields in blocks ``(..., width)``, a plan one block: each column of a plan apart would
    # be an op of its own forward and backward at every sample of a rollout.
    blocks = [torch.stack(torch.broadcast_tensors(*columns), dim=-1)]
    if layout.plan_horizon:
        blocks.append(leader_plan.to(distance_error.dtype))
    if layout.observes_slot:
        blocks.append(torch.stack(torch.broadcast_tensors(
            torch.as_tensor(distance_req, dtype=distance_error.dtype),
            torch.as_tensor(angle_req, dtype=distance_error.dtype)), dim=-1))
    if layout.followed_plan_horizon:
        blocks.append(followed_own_plan.to(distance_error.dtype))
    shape = blocks[0].shape[:-1]
    return torch.cat([block.expand(*shape, block.shape[-1]) for block in blocks], dim=-1)


# Input gains of a widened actor's slot fields: metres and radians to order one, where the
# turn rates of the plan (0.07 rad/s at the leader's limit) take ``added_input_scale``.
SLOT_INPUT_SCALES = {'required_distance_m': 1.0 / 30.0, 'required_angle_rad': 1.0 / math.pi}


def trainable_actor(actor, layout=None, added_input_scale=1.0, slot_input_gain=1.0):
    """Return an eager, trainable :class:`ExportedActor` equal to a loaded actor's module.

    With ``layout`` (a name) whose fields extend the actor's, the first layer is widened by
    zero weights for the added inputs, scaled by ``added_input_scale`` (the slot fields by
    :data:`SLOT_INPUT_SCALES`): the module computes what the source did until training moves
    those weights. ``slot_input_gain`` multiplies the slot fields' input gains and divides
    their weights, so the module computes the same function while Adam, whose steps do not
    scale with an input's size, moves its response to the slot that many times faster.

    Raises:
        ValueError: ``layout`` does not start with the actor's fields.
    """
    feedforward = actor.metadata.get('turn_rate_feedforward')
    # Of a file that also predicts its own turns (PlanningActor), the actor's part.
    state = split_state_dict(actor.module.state_dict())[0]
    fields = mdp.follower_layout(layout or actor.layout.name).fields
    if layout is not None and layout != actor.layout.name:
        old = actor.layout.size
        if fields[:old] != actor.layout.fields or len(fields) == old:
            raise ValueError(f'{actor.path}: layout {actor.layout.name!r} cannot be widened '
                             f'to {layout!r}, whose fields do not extend its own')
        weight = state['net.0.weight']
        state = dict(state)
        state['net.0.weight'] = torch.cat(
            [weight, weight.new_zeros(weight.shape[0], len(fields) - old)], dim=1)
        state['obs_scale'] = torch.cat([state['obs_scale'], state['obs_scale'].new_tensor(
            [SLOT_INPUT_SCALES.get(name, added_input_scale) for name in fields[old:]])])
    if slot_input_gain != 1.0 and set(SLOT_INPUT_SCALES) <= set(fields):
        columns = [fields.index(name) for name in SLOT_INPUT_SCALES]
        state = dict(state, obs_scale=state['obs_scale'].clone(),
                     **{'net.0.weight': state['net.0.weight'].clone()})
        state['obs_scale'][columns] *= slot_input_gain
        state['net.0.weight'][:, columns] /= slot_input_gain
    module = ExportedActor.from_state_dict(
        state, actor.layout.fields.index(feedforward) if feedforward else -1)
    module.train()
    return module


def trainable_predictor(actor, obs_scale, horizon, bound, hidden=128):
    """Return a trainable :class:`PlanPredictor` for a loaded actor's role.

    The source file's own where it has one (``plan_output``), so that a run from plan
    models goes on from their predictions; else a new one of ``hidden`` units per layer,
    which predicts nothing yet.
    """
    if 'plan_output' in actor.metadata:
        module = PlanPredictor.from_state_dict(split_state_dict(actor.module.state_dict())[1],
                                               actor.metadata['plan_output']['bound'])
    else:
        module = PlanPredictor(obs_scale, horizon, bound, hidden)
    module.train()
    return module


class WeightAverage:
    """The running mean of a set of modules' floating-point tensors, taken when told.

    ``modules`` maps names to modules; :meth:`add` adds their current tensors to the sums
    (in float64, so that the order of many small additions does not matter),
    :meth:`load_into` loads the mean into them. :meth:`state_dict` and
    :meth:`load_state_dict` carry it through a checkpoint.
    """

    def __init__(self, modules):
        self.modules = modules
        self.count = 0
        self.sums = None

    def add(self):
        """Add the modules' current tensors to the sums."""
        states = {name: module.state_dict() for name, module in self.modules.items()}
        if self.sums is None:
            self.sums = {name: {key: torch.zeros_like(value, dtype=torch.float64)
                                for key, value in state.items() if value.is_floating_point()}
                         for name, state in states.items()}
        for name, sums in self.sums.items():
            for key, total in sums.items():
                total += states[name][key]
        self.count += 1

    def load_into(self):
        """Load the mean of the added tensors into the modules (their other tensors stay)."""
        for name, module in self.modules.items():
            state = module.state_dict()
            state.update({key: (total / self.count).to(state[key].dtype)
                          for key, total in self.sums[name].items()})
            module.load_state_dict(state)

    def state_dict(self):
        """Return the count and the sums, for a checkpoint."""
        return {'count': self.count, 'sums': self.sums}

    def load_state_dict(self, state):
        """Go on from :meth:`state_dict`'s ``state``."""
        self.count, self.sums = state['count'], state['sums']


class HardEpisodes:
    """The last ``capacity`` drawn episodes of one formation that left a follower outside.

    Episodes are the tuples of :func:`draw_episodes` (start state, slots, goal), one row
    each. :meth:`mix` replays stored ones in place of the first rows of a fresh batch,
    :meth:`add` stores a batch's hard rows. Every worker holds the same store: it draws the
    same batches and adds the rows flagged over the whole batch (:meth:`WorkerGroup.total`).
    """

    def __init__(self, capacity):
        self.capacity = capacity
        self.episodes = None

    def __len__(self):
        return 0 if self.episodes is None else len(self.episodes[0])

    def mix(self, batch, fraction, rng):
        """Return ``(batch, fresh)``: ``batch`` with replayed rows first, and which are new.

        ``round(fraction * rows)`` rows (at most as many as are stored) are drawn with
        replacement from the store by ``rng``; ``fresh`` ``(rows,)`` marks the others.
        """
        rows = len(batch[0])
        count = min(round(fraction * rows), len(self))
        fresh = torch.ones(rows, dtype=torch.bool)
        if count == 0:
            return batch, fresh
        picks = torch.as_tensor(rng.integers(len(self), size=count))
        fresh[:count] = False
        return tuple(torch.cat([stored[picks], drawn[count:]])
                     for stored, drawn in zip(self.episodes, batch)), fresh

    def add(self, batch, hard):
        """Store the rows of ``batch`` where ``hard`` ``(rows,)`` is True, oldest out first."""
        if not bool(hard.any()):
            return
        rows = tuple(tensor[hard] for tensor in batch)
        if self.episodes is not None:
            rows = tuple(torch.cat([stored, new]) for stored, new in zip(self.episodes, rows))
        self.episodes = tuple(tensor[-self.capacity:] for tensor in rows)

    def state_dict(self):
        """Return the stored episodes, for a checkpoint."""
        return {'episodes': self.episodes}

    def load_state_dict(self, state):
        """Go on from :meth:`state_dict`'s ``state``."""
        self.episodes = state['episodes']


def episodes_outside_bar(rollout, batch, distance_error, angle_error, active):
    """Booleans ``(K,)``: whether a follower of each rollout ended outside the bar.

    The bar's own test (:func:`usv_formation.metrics.inside_bar`: mean absolute errors over
    the second half of the run) for the followers whose slot passes the steady-turn check;
    no controller holds the others through a long turn, so they do not make an episode hard.
    """
    _, distance, angle, _ = batch
    window = bar_window(active, 0.5)
    count = window.sum(0).clamp(min=1.0)
    with torch.no_grad():
        mean_distance = (distance_error.abs() * window).sum(0) / count
        mean_angle = torch.rad2deg((angle_error.abs() * window).sum(0) / count)
    outside = (mean_distance > metrics.BAR_DISTANCE_M) | (mean_angle > metrics.BAR_ANGLE_DEG)
    return (outside & rollout.slots_within_limits(distance, angle)).any(1)


def whole_batch(count):
    """Return ``count``: the ``total`` of a batch that one process rolls out whole."""
    return count


class ChainRollout:
    """Differentiable rollouts of one formation with every follower's actor in the loop.

    Args:
        formation: :class:`usv_formation.formation.Formation`, leader first.
        limits: :class:`usv_formation.kinematics.VesselLimits`.
        leader, followers: the leader's TorchScript module (not trained) and
            ``{'left': module, 'right': module}``.
        layout: the followers' observation layout name.
        dtype: torch dtype of the rollout.
        state_grad_clip: > 0: the norm each rollout's state gradient is clipped to at every
            sample on the backward pass (``ChainTuningConfig.state_grad_clip``).
        chain_gradient_scale: the factor on the gradient from each follower's observation and
            errors into the vessel it follows (``ChainTuningConfig.chain_gradient_scale``).
        predictors: for a layout that observes the followed vessel's plan,
            ``{'left': f, 'right': f}``: each follower's prediction of its own next turn
            commands from its observation (:class:`usv_policy.actor.PlanPredictor`, or a
            loaded file's ``plan`` method).
        leader_ease_out_s: the leader's ease-out time
            (:func:`usv_formation.mdp.ease_out_of_turn`; a loaded leader's ``ease_out_s``).
    """

    def __init__(self, formation, limits, leader, followers, layout, dtype=torch.float32,
                 state_grad_clip=0.0, predictors=None, chain_gradient_scale=1.0,
                 leader_ease_out_s=0.0):
        topology = formation.topology()
        self.leader_ease_out_s = leader_ease_out_s
        self.chain_gradient_scale = chain_gradient_scale
        self.topology = topology
        self.predictors = predictors
        self.followed_plan_horizon = mdp.follower_layout(layout).followed_plan_horizon
        self.plan_records = []
        self.limits = limits
        self.leader = leader
        self.followers = followers
        self.layout = layout
        self.plan_horizon = mdp.follower_layout(layout).plan_horizon
        self.dtype = dtype
        self.state_grad_clip = state_grad_clip
        self.follower_index = torch.as_tensor(topology.follower_index)
        self.followed = torch.as_tensor(topology.followed[topology.follower_index])
        column = {int(n): c for c, n in enumerate(topology.follower_index)}
        self.followed_is_leader = (self.followed == 0)[None, :, None]
        self.followed_column = torch.as_tensor([column.get(int(m), 0) for m in self.followed])
        side = topology.side[topology.follower_index]
        self.side = torch.as_tensor(side, dtype=dtype)
        # Each actor sees only its own side's followers; ``unsort`` restores formation order.
        self.by_side = {'left': torch.as_tensor(np.flatnonzero(side == LEFT)),
                        'right': torch.as_tensor(np.flatnonzero(side != LEFT))}
        self.unsort = torch.argsort(torch.cat([self.by_side['left'], self.by_side['right']]))
        bounds = kinematics.action_bounds(topology.is_leader, limits)
        self.bounds = types.SimpleNamespace(**{
            name: torch.as_tensor(np.minimum(getattr(bounds, name), np.finfo(np.float32).max),
                                  dtype=dtype)
            for name in ('accel_max', 'turn_rate_max', 'speed_min', 'speed_max')})

    def actions(self, state, previous, distance, angle, goal, leader_plan=None,
                followed_own_plan=None):
        """``(accel, turn_rate)``, each ``(K, N)``, of every vessel at this sample.

        ``leader_plan`` ``(K, PLAN_HORIZON)``: the leader's commands from this sample on;
        ``followed_own_plan`` ``(K, F, PLAN_HORIZON)``: the followed vessels'. With predictors,
        each follower's prediction of its own next commands is left in ``self.prediction``.
        """
        own = state[:, self.follower_index]
        followed = self.followed_states(state)
        observation = follower_observation(
            own, followed, self.side, distance, angle, self.limits.formation_speed,
            self.layout, self.followed_states(previous), self.limits.sample_time,
            None if leader_plan is None else leader_plan[:, None], followed_own_plan)
        observation = observation.float()
        action = self.per_side(self.followers, observation)
        if self.followed_plan_horizon:
            # Trained on its own loss only: the observation it sees carries no gradient.
            self.prediction = self.per_side(self.predictors, observation.detach())
        action = action.to(self.dtype)
        return self.with_leader(state, goal, action[..., 0], action[..., 1], leader_plan)

    def followed_states(self, states):
        """Each follower's followed vessel in ``states`` ``(..., N, 4)``, ``(..., F, 4)``.

        Its gradient is scaled by ``chain_gradient_scale`` on the way back.
        """
        return scale_gradient(states[..., self.followed, :], self.chain_gradient_scale)

    def per_side(self, modules, observation):
        """Run each side's module (``{'left': m, 'right': m}``) on its followers' ``(K, F, D)``.

        Returns the outputs ``(K, F, ...)`` in formation order.
        """
        return torch.cat([modules[role](observation[:, rows])
                          for role, rows in self.by_side.items()], 1)[:, self.unsort]

    def followed_own_plans(self, leader_plan, own_plans, rows):
        """Return the followed vessels' plans ``(R, F, H)`` at this sample for the copies ``rows``.

        Behind the leader its plan; behind a follower that follower's prediction of the
        previous sample (``own_plans`` ``(K, F, H)``, ``None`` at the first sample, where the
        leader's plan stands in for every vessel's).
        """
        horizon = self.followed_plan_horizon
        leader = leader_plan[:, None, :horizon].expand(-1, len(self.followed), -1)
        if own_plans is None:
            return leader
        return torch.where(self.followed_is_leader, leader,
                           own_plans[rows][:, self.followed_column].to(leader.dtype))

    def plan_loss(self, total=whole_batch):
        """Mean squared error (in units of the turn-rate bound) of the last run's plans.

        A prediction made at sample ``k`` is scored against the follower's commands at
        samples ``k + 1`` to ``k + H`` that its copy still steps. ``total``: as in
        :func:`chain_loss`.
        """
        prediction, turn, stepped = (torch.stack(x) for x in zip(*self.plan_records))
        bound = float(self.bounds.turn_rate_max[1])
        error, count = prediction.new_zeros(()), prediction.new_zeros(())
        for j in range(min(self.followed_plan_horizon, len(turn) - 1)):
            later = slice(1 + j, None)
            weight = stepped[later][..., None]
            difference = (prediction[:len(turn) - 1 - j, ..., j] - turn[later]) / bound
            error = error + (difference ** 2 * weight).sum()
            count = count + weight.sum() * difference.shape[-1]
        return error / total(count.detach()).clamp(min=1.0)

    def with_leader(self, state, goal, follower_accel, follower_turn_rate, leader_plan=None):
        """Prepend the (untrained) leader's action to the followers' ``(K, F)`` actions.

        The leader's turn is its actor's, or the first entry of ``leader_plan``, which is
        the same value, already computed.
        """
        leader_turn = (self.leader_turn(state[:, 0], goal) if leader_plan is None
                       else leader_plan[:, :1])
        accel = torch.cat([torch.zeros_like(leader_turn), follower_accel], 1)
        return accel, torch.cat([leader_turn, follower_turn_rate], 1)

    def leader_turn(self, leader, goal):
        """Return the leader's turn rate ``(K, 1)`` at its states ``(K, 4)``.

        Its actor's, eased out of turns and held at 0 while the goal is inside its turning
        circle as the product's leader is (:func:`usv_formation.mdp.ease_out_of_turn`,
        :func:`usv_formation.mdp.escape_turning_circle`), by the same core functions on the
        states' values: the leader's path carries no gradient.
        """
        bearing = torch.atan2(goal[:, 1] - leader[:, kinematics.Y],
                              goal[:, 0] - leader[:, kinematics.X])
        with torch.no_grad():
            turn = self.leader(
                wrap_angle(bearing - leader[:, kinematics.HEADING])[:, None].float()
            ).to(self.dtype)
        leader_values, goal_values = leader.detach().numpy(), goal.detach().numpy()
        turn_rate_max = float(self.leader.action_bound[0])
        turn = mdp.ease_out_of_turn(turn.numpy()[:, 0], leader_values, goal_values[:, 0],
                                    goal_values[:, 1], turn_rate_max, self.leader_ease_out_s)
        turn = mdp.escape_turning_circle(turn, leader_values, goal_values[:, 0],
                                         goal_values[:, 1], turn_rate_max,
                                         self.limits.sample_time)
        return torch.as_tensor(turn, dtype=self.dtype)[:, None]

    def leader_plans(self, leader, goal, samples):
        """Return the leader's turn commands at its next ``samples`` samples, ``(K, samples)``.

        The leader ignores its followers, so its path is rolled out alone, as
        :func:`usv_formation.mdp.leader_plan` does at every sample.
        """
        bounds = types.SimpleNamespace(**{name: value[:1]
                                          for name, value in vars(self.bounds).items()})
        state, turns = leader[:, None], []
        for _ in range(samples):
            turn = self.leader_turn(state[:, 0], goal)
            turns.append(turn[:, 0])
            state = step(state, torch.zeros_like(turn), turn, bounds, self.limits.sample_time)
        return torch.stack(turns, 1)

    def run(self, state, distance, angle, goal, steps, goal_tolerance):
        """Roll out ``steps`` samples; return the states ``(S + 1, K, N, 4)`` and ``active``.

        ``active`` ``(S + 1, K)`` is 1 up to and including the sample where a copy's leader
        first comes within ``goal_tolerance`` of its goal (where the evaluator stops) and 0
        after it. Only the copies still counting are stepped: the others keep their last
        state, which no loss sees, and so cost nothing (30 % of a training batch's samples).
        ``commands`` then holds every sample's ``(accel, turn_rate)`` of the copies stepped,
        and ``plan_records`` what :meth:`plan_loss` scores.
        """
        states, active = [state], [torch.ones(state.shape[0], dtype=self.dtype)]
        previous = state
        plans = (self.leader_plans(state[:, 0], goal, steps + self.plan_horizon)
                 if self.plan_horizon else None)
        own_plans, self.plan_records, self.commands = None, [], []
        for sample in range(steps):
            rows = torch.nonzero(active[-1]).flatten()
            plan = None if plans is None else plans[rows, sample:sample + self.plan_horizon]
            ahead = (self.followed_own_plans(plan, own_plans, rows)
                     if self.followed_plan_horizon else None)
            accel, turn_rate = self.actions(state[rows], previous[rows], distance[rows],
                                            angle[rows], goal[rows], plan, ahead)
            self.commands.append((accel, turn_rate))
            if self.followed_plan_horizon:
                made = self.prediction.new_zeros(state.shape[0], *self.prediction.shape[1:])
                made = made.index_copy(0, rows, self.prediction)
                turn = turn_rate.new_zeros(state.shape[0], turn_rate.shape[1] - 1)
                turn = turn.index_copy(0, rows, turn_rate[:, 1:].detach())
                own_plans = made.detach().to(self.dtype)
                self.plan_records.append((made.float(), turn.float(), active[-1].float()))
            previous, state = state, state.index_copy(
                0, rows, step(state[rows], accel, turn_rate, self.bounds,
                              self.limits.sample_time))
            if self.state_grad_clip > 0.0 and state.requires_grad:
                state.register_hook(self._clip_state_gradient)
            arrived = torch.hypot(goal[:, 0] - previous[:, 0, kinematics.X],
                                  goal[:, 1] - previous[:, 0, kinematics.Y]) <= goal_tolerance
            states.append(state)
            active.append(active[-1] * (~arrived).to(self.dtype))
        return torch.stack(states), torch.stack(active)

    def _clip_state_gradient(self, gradient):
        norm = gradient.flatten(1).norm(dim=1).clamp(min=1e-30)
        scale = (self.state_grad_clip / norm).clamp(max=1.0)
        return gradient * scale.view(-1, *(1,) * (gradient.dim() - 1)).to(gradient.dtype)

    def slots_within_limits(self, distance, angle):
        """Booleans ``(K, F)``: whether each follower's slot passes the steady-turn check.

        ``distance`` and ``angle`` ``(K, F)`` are the episodes' slots, followers in
        formation order (:meth:`usv_formation.formation.Topology.slots_within_limits`).
        """
        followers = self.topology.follower_index
        slots = []
        for values in (distance, angle):
            full = np.zeros((values.shape[0], len(self.topology.followed)))
            full[:, followers] = values.detach().numpy()
            slots.append(full)
        within = self.topology.slots_within_limits(self.limits, *slots)
        return torch.as_tensor(within[:, followers])

    def errors(self, states, distance, angle):
        """Every follower's ``(distance_error, angle_error)`` at every sample, ``(S+1, K, F)``."""
        return follower_errors(states[..., self.follower_index, :],
                               self.followed_states(states), self.side, distance, angle)


def chain_loss(distance_error, angle_error, active, config, smooth=1e-3, total=whole_batch,
               weight=None, window_start=None):
    """Return the loss of one batch of rollouts under ``config.objective``.

    ``'samples'``: the mean over every counted sample (from ``loss_start``) and follower of
    ``|d err| / distance_scale_m + |angle err| / angle_scale_deg``. ``'bar'``: what the bar
    scores, each follower's mean errors over the second half of its copy's run (from
    ``config.bar_window_start`` of the way into it; the run ends where the leader arrives,
    as in :func:`usv_formation.metrics.summarize_run`), in
    the same units, squared so that the followers furthest outside weigh most (linearly
    beyond ``config.outlier_cap``, if > 0), plus ``config.bar_count_weight`` times a smooth
    count of the followers outside the bar (:func:`soft_outside`), and averaged. ``|x|`` is
    ``sqrt(x^2 + smooth)``, whose gradient is defined at 0. ``total``
    (:meth:`WorkerGroup.total`) turns the counts the averages divide by into those of the
    whole batch, of which this is one worker's part.
    ``weight``, if given, weighs each follower of each rollout: ``(K, F)`` both of its
    errors alike, ``(2, K, F)`` its distance and its angle error apart; its distance weight
    is what it counts for in the averages' divisors. ``window_start`` (``'bar'`` only), if
    given, is the first sample of every follower's window in place of its run's half.
    """
    distance = torch.sqrt((distance_error / config.distance_scale_m) ** 2 + smooth)
    angle = torch.sqrt((angle_error / math.radians(config.angle_scale_deg)) ** 2 + smooth)
    if weight is not None and weight.dim() == 2:
        weight = weight.expand(2, *weight.shape)
    if config.objective == 'bar':
        window = (bar_window(active, config.bar_window_start) if window_start is None
                  else counted_samples(active, window_start))
        count = window.sum(0).clamp(min=1.0)
        means = torch.stack([(distance * window).sum(0) / count,
                             (angle * window).sum(0) / count])
        cap = config.outlier_cap
        if cap > 0.0:
            squares = torch.where(means < cap, means ** 2, 2.0 * cap * means - cap ** 2)
        else:
            squares = means ** 2
        if config.bar_count_weight > 0.0:
            # Counted with the follower's distance weight, the one the divisors count.
            squares = torch.cat([squares[:1] + config.bar_count_weight
                                 * soft_outside(means, config.bar_count_width), squares[1:]])
        if weight is None:
            return squares.sum() / total(squares.new_tensor(float(squares[0].numel())))
        return (squares * weight).sum() / total(weight[0].sum()).clamp(min=1e-6)
    window = counted_samples(active, config.loss_start)
    if weight is None:
        return window_mean(distance + angle, window, total)
    weighted = (distance * weight[0] + angle * weight[1]) * window
    return weighted.sum() / total((window * weight[0]).sum()).clamp(min=1.0)


def soft_outside(means, width):
    """Return a smooth count ``(K, F)`` of followers whose mean errors ``(2, K, F)`` pass 1.

    ``1 - sigmoid((1 - mean_d) / width) * sigmoid((1 - mean_a) / width)``: 1 outside the
    bar on either error, 0 well inside it on both, its gradient largest within about
    ``width`` of the bar's edge and small far beyond it.
    """
    return 1.0 - torch.sigmoid((1.0 - means) / width).prod(0)


def bar_window(active, fraction):
    """Weights ``(S + 1, K, 1)``: each copy's active samples from ``fraction`` of its run on.

    A copy's run ends where its leader arrives; ``fraction`` 0.5 is the bar's second half
    (:func:`usv_formation.metrics.summarize_run`).
    """
    runs = active.sum(0) - 1.0
    return counted_samples(active, (runs * fraction).floor().long()[None, :])


def counted_samples(active, first):
    """Weights ``(S + 1, K, 1)``: 1 for the active samples from sample ``first`` on."""
    sample = torch.arange(active.shape[0])[:, None]
    return (active * (sample >= first))[..., None]


def window_mean(values, window, total=whole_batch):
    """Mean of ``values`` ``(S + 1, K, F)`` over the samples ``window`` weights.

    ``total``: as in :func:`chain_loss`.
    """
    window = window.expand_as(values)
    return (values * window).sum() / total(window.sum()).clamp(min=1.0)


def separation_penalty(states, active, config, total=whole_batch):
    """``separation_weight`` x mean over active samples of the pairs' closeness penalty.

    ``total``: as in :func:`chain_loss`.
    """
    if config.separation_m <= 0.0:
        return states.new_zeros(())
    position = states[..., :2]
    gap = position[..., :, None, :] - position[..., None, :, :]
    pairs = torch.triu_indices(states.shape[-2], states.shape[-2], offset=1)
    distance = torch.sqrt((gap[..., pairs[0], pairs[1], :] ** 2).sum(-1) + 1e-6)
    penalty = (torch.relu(1.0 - distance / config.separation_m) ** 2).sum(-1)
    return (config.separation_weight * (penalty * active).sum()
            / total(active.sum()).clamp(min=1.0))


def episode_options(config, layout):
    """Return the options :class:`usv_policy.train.TrainingFormation` reads."""
    # The env computes rewards this stage does not use; eq. (24)'s weight is the paper's.
    return types.SimpleNamespace(**dict(dataclasses.asdict(config), follower_layout=layout,
                                        angle_weight=1.0))


def draw_episodes(envs):
    """Reset the trainer's env to new episodes; return start state, slots and goals."""
    envs.reset()
    env = envs.env
    return (torch.as_tensor(env.state, dtype=torch.float32),
            torch.as_tensor(env.distance, dtype=torch.float32),
            torch.as_tensor(env.angle, dtype=torch.float32),
            torch.as_tensor(env.goal, dtype=torch.float32))


def export(followers, source, out_dir, record, layout, predictors=None, leader_ease_out_s=0.0):
    """Write the tuned follower actors (``layout``) and the source's leader to ``out_dir``.

    With ``predictors`` each follower file also carries its plan predictor (``plan``). The
    leader's file records ``leader_ease_out_s``, the leader law the followers were tuned
    behind (none, as the paper's, when 0).
    """
    os.makedirs(out_dir, exist_ok=True)
    if os.path.abspath(source) != os.path.abspath(out_dir):
        shutil.copyfile(os.path.join(source, 'leader.pt'), os.path.join(out_dir, 'leader.pt'))
    with open(os.path.join(source, 'leader.json'), encoding='utf-8') as stream:
        leader_meta = json.load(stream)
    leader_meta.pop(EASE_OUT_FIELD, None)
    if leader_ease_out_s > 0.0:
        leader_meta[EASE_OUT_FIELD] = leader_ease_out_s
    write_metadata(os.path.join(out_dir, 'leader.json'), leader_meta)
    for role in FOLLOWER_ROLES:
        with warnings.catch_warnings():
            # TorchScript is deprecated in torch 2.13 but is the format the nodes load.
            warnings.simplefilter('ignore', DeprecationWarning)
            module = followers[role].eval()
            if predictors:
                module = PlanningActor(module, predictors[role].eval())
            scripted = torch.jit.script(module)
        scripted.save(os.path.join(out_dir, f'{role}.pt'))
        with open(os.path.join(source, f'{role}.json'), encoding='utf-8') as stream:
            meta = json.load(stream)
        # The source's figures describe the untuned actors; `evaluate --record` adds new ones.
        meta.pop('evaluation', None)
        if meta['observation_layout']['name'] != layout:
            meta['widened_inputs'] = list(mdp.follower_layout(layout).fields[
                len(meta['observation_layout']['fields']):])
            meta['observation_layout'] = mdp.follower_layout(layout).as_dict()
        meta['git_commit'] = git_commit()
        meta['torch_version'] = torch.__version__
        meta['chain_tuning'] = record
        if predictors:
            # A prediction made at step k is for steps k + 1 to k + horizon.
            meta['plan_output'] = {'horizon': mdp.follower_layout(layout).followed_plan_horizon,
                                   'unit': 'rad/s', 'bound': predictors[role].bound,
                                   'first_step': 'next'}
        write_metadata(os.path.join(out_dir, f'{role}.json'), meta)


def parse_args(argv=None):
    """Command line: ``--config``, ``--set key=value`` (repeatable), ``--resume``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--config', default='params/chain_tuning.yaml',
                        help='YAML with ChainTuningConfig fields (default %(default)s)')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='override one field (YAML value), repeatable')
    parser.add_argument('--resume', help='checkpoint to resume from (its config is used)')
    return parser.parse_args(argv)


def main(argv=None):
    """Console entry point (``ros2 run usv_policy chain_tune``); returns the exit code.

    A bad option or file is reported in one line (exit code 2); Ctrl-C stops the run and
    points at the newest checkpoint (exit 130).
    """
    return run_command('chain_tune', run, argv)


def run(argv=None):
    """Tune, checkpoint and export; return the export directory."""
    args = parse_args(argv)
    checkpoint = None
    if args.resume:
        checkpoint = torch.load(args.resume, weights_only=False)
        config = ChainTuningConfig(**checkpoint['config'])
        for item in args.set:
            key, _, value = item.partition('=')
            if key not in EXPORT_OPTIONS:
                raise ValueError(f'{key}: a resumed run keeps the config of its checkpoint; '
                                 f'only {list(EXPORT_OPTIONS)} can be set')
            setattr(config, key, value)
    else:
        config = ChainTuningConfig.from_yaml(args.config, args.set)
    if not config.run_name:
        config.run_name = f'chain-seed{config.seed}-{time.strftime("%Y%m%d-%H%M%S")}'
    if config.workers == 1:
        return tune(config, checkpoint, WorkerGroup())
    # A missing or refused file is reported once, here, before any helper reads it too.
    limits = kinematics.VesselLimits.from_yaml(config.vessels)
    for role in ('leader', *FOLLOWER_ROLES):
        load_actor(config.init_from, role, model_follower_layout(config.init_from), limits)
    for path in (config.formation, *config.alternate_formations):
        formation_lib.load_formation(path)
    rendezvous = tempfile.mkdtemp(prefix='chain_tune-')
    context = torch.multiprocessing.get_context('spawn')
    helpers = [context.Process(target=helper_main, daemon=True,
                               args=(rank, config, args.resume, rendezvous))
               for rank in range(1, config.workers)]
    for helper in helpers:
        helper.start()
    group = WorkerGroup.join(0, config.workers, rendezvous)
    # SIGTERM (`timeout`, a supervisor) stops the run as Ctrl-C does, helpers and all.
    default_sigterm = signal.signal(signal.SIGTERM, interrupt)
    finished = False
    try:
        export_dir = tune(config, checkpoint, group)
        finished = True
        return export_dir
    except RuntimeError as error:
        # A helper that stopped leaves worker 0 with a broken collective (the helper has
        # said why); any other error is this process's own.
        for helper in helpers:
            helper.join(timeout=5.0)
        failed = [rank for rank, helper in enumerate(helpers, 1)
                  if helper.exitcode not in (None, 0)]
        if not failed:
            raise
        raise ChildProcessError(f'chain tuning worker(s) {failed} stopped, and so did this '
                                f'run: {error}') from None
    finally:
        # Helpers end with the run; after a failure or Ctrl-C they wait at a collective.
        for helper in helpers:
            if finished:
                helper.join(timeout=WORKER_TIMEOUT_S)
            if helper.is_alive():
                helper.terminate()
            helper.join()
        group.leave()
        shutil.rmtree(rendezvous, ignore_errors=True)
        signal.signal(signal.SIGTERM, default_sigterm)


def interrupt(signum, frame):
    """Raise ``KeyboardInterrupt``: a signal handler that makes a signal count as Ctrl-C."""
    raise KeyboardInterrupt


def helper_main(rank, config, resume, rendezvous):
    """Run worker ``rank`` (not 0): roll out its rows of every step, and nothing else.

    It ignores Ctrl-C, which worker 0 answers for the run (it stops its helpers).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    group = WorkerGroup.join(rank, config.workers, rendezvous)
    try:
        tune(config, None if resume is None else torch.load(resume, weights_only=False), group)
    except (ValueError, OSError, RuntimeError) as error:
        # Worker 0 stops its helpers before it ends; a collective that fails here means
        # that it died, or that this helper did something wrong, which only it can say.
        print(f'chain_tune: worker {rank}: error: {error}', file=sys.stderr)
        sys.exit(1)
    finally:
        group.leave()


class WorkerGroup:
    """The processes of one run that share each step's rollouts (``config.workers``).

    Every worker draws the same episodes from the same seed and rolls out its own rows of
    them (:meth:`rows`); the averages of the loss divide by the whole batch's counts
    (:meth:`total`) and the gradients are summed (:meth:`sum_gradients`), so every worker
    takes the same step, the one a single process would take up to the order of the sums.
    Worker 0 logs, validates, checkpoints and exports. Made without arguments: one worker.
    """

    def __init__(self, rank=0, size=1):
        self.rank = rank
        self.size = size

    @classmethod
    def join(cls, rank, size, rendezvous):
        """Join the gloo process group of ``size`` workers that meet in ``rendezvous``."""
        torch.distributed.init_process_group(
            'gloo', init_method='file://' + os.path.join(rendezvous, 'store'), rank=rank,
            world_size=size, timeout=datetime.timedelta(seconds=WORKER_TIMEOUT_S))
        return cls(rank, size)

    def leave(self):
        """Leave the process group, if any."""
        if self.size > 1 and torch.distributed.is_initialized():
            torch.distributed.destroy_process_group()

    def rows(self, count):
        """Return the indices of this worker's episodes in a batch of ``count``."""
        return torch.as_tensor(np.array_split(np.arange(count), self.size)[self.rank])

    def total(self, value):
        """Return the sum of ``value`` over the workers (a constant: no gradient flows back)."""
        if self.size == 1:
            return value
        value = value.detach().clone()
        torch.distributed.all_reduce(value)
        return value

    def sum_gradients(self, parameters):
        """Replace every parameter's gradient by its sum over the workers."""
        if self.size == 1:
            return
        flat = torch.cat([p.grad.flatten() for p in parameters])
        torch.distributed.all_reduce(flat)
        for p, part in zip(parameters, flat.split([p.numel() for p in parameters])):
            p.grad.copy_(part.view_as(p))


def tune(config, checkpoint, group):
    """Run ``config`` (from ``checkpoint``, if given) as worker ``group.rank``.

    Returns the export directory (worker 0) or ``None`` (the others).
    """
    lead = group.rank == 0
    torch.set_num_threads(config.threads)
    rng = seed_everything(config.seed)

    # The source actors, loaded and validated by the policy nodes' loader.
    limits = kinematics.VesselLimits.from_yaml(config.vessels)
    source_layout = model_follower_layout(config.init_from)
    layout = config.follower_layout or source_layout
    leader = load_actor(config.init_from, 'leader', source_layout, limits).module
    sources = {role: load_actor(config.init_from, role, source_layout, limits)
               for role in FOLLOWER_ROLES}
    followers = {role: trainable_actor(sources[role], layout, config.added_input_scale,
                                       config.slot_input_gain)
                 for role in FOLLOWER_ROLES}
    parameters = [p for role in FOLLOWER_ROLES for p in followers[role].parameters()]
    optimizer = torch.optim.Adam(parameters, lr=config.lr)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, config.iterations)
    horizon = mdp.follower_layout(layout).followed_plan_horizon
    predictors = {role: trainable_predictor(sources[role], followers[role].obs_scale, horizon,
                                            limits.follower_turn_rate_max, config.plan_hidden)
                  for role in FOLLOWER_ROLES} if horizon else {}
    plan_parameters = [p for predictor in predictors.values() for p in predictor.parameters()]
    plan_optimizer = torch.optim.Adam(plan_parameters, lr=config.plan_lr) if horizon else None

    # Episodes: the trainer's env (goals, slots and start offsets) with this stage's options,
    # one env and one rollout per formation rolled out in turn.
    formations = [formation_lib.load_formation(path)
                  for path in (config.formation, *config.alternate_formations)]
    # The env draws the episodes; its observations go unused, so any layout it computes does.
    envs = [TrainingFormation(episode_options(config, 'paper'), formation, limits, rng)
            for formation in formations]
    rollouts = [ChainRollout(formation, limits, leader, followers, layout,
                             state_grad_clip=config.state_grad_clip, predictors=predictors,
                             chain_gradient_scale=config.chain_gradient_scale,
                             leader_ease_out_s=config.leader_ease_out_s)
                for formation in formations]
    replays = [HardEpisodes(config.hard_replay_capacity) for _ in formations]
    # (rollout, episodes) per formation; the validation loss is their mean.
    validation = None
    if config.validation_envs and lead:
        validation_options = episode_options(
            dataclasses.replace(config, num_envs=config.validation_envs), 'paper')
        validation = [(rollout, draw_episodes(TrainingFormation(
            validation_options, formation, limits,
            np.random.default_rng(config.validation_seed))))
            for formation, rollout in zip(formations, rollouts)]
    # (iteration, validation loss) rows, and the lowest one's followers.
    validations, best = [], {'iteration': None, 'loss': math.inf, 'followers': None}
    average = WeightAverage({**{role: followers[role] for role in FOLLOWER_ROLES},
                             **{f'{role}_plan': predictors[role] for role in predictors}})

    def validate(iteration):
        with torch.no_grad():
            loss = float(np.mean([float(batch_loss(rollout, episodes, config)[0])
                                  for rollout, episodes in validation]))
        validations.append((iteration, loss))
        if loss < best['loss']:
            # The predictors of the same iteration: the plans those followers were fed.
            best.update(iteration=iteration, loss=loss, followers={
                role: {k: v.clone() for k, v in followers[role].state_dict().items()}
                for role in FOLLOWER_ROLES}, predictors={
                role: {k: v.clone() for k, v in predictors[role].state_dict().items()}
                for role in predictors})

    start, elapsed_before, history = 0, 0.0, []
    if checkpoint is not None:
        for role in FOLLOWER_ROLES:
            followers[role].load_state_dict(checkpoint[role])
            if horizon:
                predictors[role].load_state_dict(checkpoint['predictors'][role])
        if horizon:
            plan_optimizer.load_state_dict(checkpoint['plan_optimizer'])
        optimizer.load_state_dict(checkpoint['optimizer'])
        schedule.load_state_dict(checkpoint['schedule'])
        rng.bit_generator.state = checkpoint['numpy_rng']
        # Checkpoints written before alternate_formations hold one env's state.
        env_states = checkpoint.get('env_rngs') or [checkpoint['env_rng']]
        for env, state in zip(envs, env_states, strict=True):
            env.env._rng.bit_generator.state = state
        start, elapsed_before = checkpoint['iteration'], checkpoint['elapsed']
        history = checkpoint['history']
        validations[:] = checkpoint['validations']
        best.update(checkpoint['best'])
        if 'weight_average' in checkpoint:
            average.load_state_dict(checkpoint['weight_average'])
        for replay, state in zip(replays, checkpoint.get('hard_replays', ())):
            replay.load_state_dict(state)
        if lead:
            print(f'resumed {config.run_name} at iteration {start}', flush=True)
    run_dir = os.path.join(config.checkpoint_dir, config.run_name)
    if lead:
        os.makedirs(run_dir, exist_ok=True)
        print(f'run {config.run_name}: {config.iterations} iterations x {config.num_envs} '
              f'rollouts of {config.max_steps} samples, from {config.init_from}'
              + (f', {config.workers} workers' if config.workers > 1 else ''), flush=True)

    def save_checkpoint(iteration, elapsed):
        state = {'config': dataclasses.asdict(config), 'iteration': iteration,
                 'elapsed': elapsed, 'history': history,
                 'optimizer': optimizer.state_dict(), 'schedule': schedule.state_dict(),
                 'numpy_rng': rng.bit_generator.state,
                 'env_rngs': [env.env._rng.bit_generator.state for env in envs],
                 'validations': validations, 'best': best,
                 'weight_average': average.state_dict(),
                 'hard_replays': [replay.state_dict() for replay in replays],
                 **{role: followers[role].state_dict() for role in FOLLOWER_ROLES}}
        if horizon:
            state['predictors'] = {role: predictors[role].state_dict()
                                   for role in FOLLOWER_ROLES}
            state['plan_optimizer'] = plan_optimizer.state_dict()
        tmp = os.path.join(run_dir, 'latest.pt.tmp')
        torch.save(state, tmp)
        os.replace(tmp, os.path.join(run_dir, 'latest.pt'))

    t0 = time.time()
    last_log = -math.inf
    if validation is not None and not validations:
        validate(0)
    rows = group.rows(config.num_envs)
    for iteration in range(start, config.iterations):
        turn = iteration % len(rollouts)
        rollout = rollouts[turn]
        batch = draw_episodes(envs[turn])
        if config.hard_replay_fraction:
            batch, fresh = replays[turn].mix(batch, config.hard_replay_fraction, rng)
        part = tuple(tensor[rows] for tensor in batch)
        loss, distance_error, angle_error, active = batch_loss(rollout, part, config,
                                                               group.total)
        if config.hard_replay_fraction:
            # Each worker flags its own rows; their sum is the whole batch's flags.
            hard = torch.zeros(config.num_envs)
            hard[rows] = episodes_outside_bar(rollout, part, distance_error, angle_error,
                                              active).float()
            replays[turn].add(batch, (group.total(hard) > 0.0) & fresh)
        optimizer.zero_grad()
        if horizon:
            plan_optimizer.zero_grad()
            plan_loss = rollout.plan_loss(group.total)
            (loss + plan_loss).backward()
            group.sum_gradients(plan_parameters)
            torch.nn.utils.clip_grad_norm_(plan_parameters, config.grad_clip)
            plan_optimizer.step()
        else:
            loss.backward()
        group.sum_gradients(parameters)
        torch.nn.utils.clip_grad_norm_(parameters, config.grad_clip)
        optimizer.step()
        schedule.step()
        history.append(summarize_batch(loss, distance_error, angle_error, active, config,
                                       group.total))
        if horizon:
            history[-1].append(float(group.total(plan_loss.detach())))
        elapsed = elapsed_before + time.time() - t0
        done = iteration + 1
        if not lead:
            continue
        if (config.weight_average_start and done >= config.weight_average_start
                and done % config.weight_average_every == 0):
            average.add()
        if validation is not None and (done % config.validate_every == 0
                                       or done == config.iterations):
            validate(done)
        if done % config.checkpoint_every == 0 or done == config.iterations:
            save_checkpoint(done, elapsed)
        if time.time() - last_log >= config.log_every_s or done == config.iterations:
            last_log = time.time()
            recent = np.array(history[-20:])
            per_iteration = (time.time() - t0) / (done - start)
            selected = (f' | validation {validations[-1][1]:.3f} (best {best["loss"]:.3f} at '
                        f'{best["iteration"]})' if validations else '')
            print(f'iteration {done}/{config.iterations} loss {recent[:, 0].mean():.3f} '
                  f'derr {recent[:, 1].mean():.2f}m aerr {recent[:, 2].mean():.2f}deg '
                  f'elapsed {elapsed:.0f}s eta {per_iteration * (config.iterations - done):.0f}s'
                  + (f' plan {recent[:, 3].mean():.4f}' if horizon else '')
                  + selected, flush=True)
    if not lead:
        return None
    elapsed = elapsed_before + time.time() - t0
    # One row per iteration: loss, mean |d err| (m), mean |angle err| (deg) (usv_policy.report)
    # and, for a layout that observes the followed vessel's plan, the plan loss.
    np.save(os.path.join(run_dir, 'history.npy'), np.array(history))
    record = {'config': dataclasses.asdict(config), 'iterations': config.iterations,
              'wall_time_s': round(elapsed, 1),
              'final_loss': float(np.mean([h[0] for h in history[-20:]])),
              'source': config.init_from}
    if best['followers'] is not None:
        for role in FOLLOWER_ROLES:
            followers[role].load_state_dict(best['followers'][role])
        for role, predictor in predictors.items():
            predictor.load_state_dict(best['predictors'][role])
        record['validation'] = {'exported_iteration': best['iteration'],
                                'exported_loss': best['loss'], 'scores': validations}
    if average.count:
        average.load_into()
        record['weight_average'] = {'start': config.weight_average_start,
                                    'every': config.weight_average_every,
                                    'iterates': average.count}
    export(followers, config.init_from, config.export_dir, record, layout, predictors,
           config.leader_ease_out_s)
    print(f'done in {elapsed:.0f} s; exported {config.export_dir}'
          + (f' (iteration {best["iteration"]}, validation loss {best["loss"]:.3f})'
             if best['followers'] is not None else ''), flush=True)
    return config.export_dir


def batch_loss(rollout, batch, config, total=whole_batch):
    """Roll ``batch`` (:func:`draw_episodes`) out; return the loss, the errors and ``active``.

    ``total``: as in :func:`chain_loss`, for a batch that is one worker's part.
    """
    state, distance, angle, goal = batch
    states, active = rollout.run(state, distance, angle, goal, config.max_steps,
                                 config.goal_tolerance)
    distance_error, angle_error = rollout.errors(states, distance, angle)
    weight = None
    slot_weight = config.infeasible_slot_weight
    angle_weight = slot_weight * config.infeasible_slot_angle_share
    if (slot_weight, angle_weight) != (1.0, 1.0):
        within = rollout.slots_within_limits(distance, angle)
        weight = torch.stack([torch.where(within, 1.0, slot_weight),
                              torch.where(within, 1.0, angle_weight)]).to(distance_error.dtype)
    loss = (chain_loss(distance_error, angle_error, active, config, total=total, weight=weight)
            + separation_penalty(states, active, config, total))
    return loss, distance_error, angle_error, active


def summarize_batch(loss, distance_error, angle_error, active, config, total=whole_batch):
    """``[loss, mean |d err| m, mean |angle err| deg]``, errors from ``loss_start`` on.

    The errors are for the progress lines only, on every objective the same window.
    ``total``: as in :func:`chain_loss`; the loss and the means are then this worker's
    parts of them, which it sums.
    """
    window = counted_samples(active, config.loss_start)
    with torch.no_grad():
        return [float(total(loss.detach())),
                float(total(window_mean(distance_error.abs(), window, total))),
                math.degrees(float(total(window_mean(angle_error.abs(), window, total))))]


if __name__ == '__main__':
    sys.exit(main())
