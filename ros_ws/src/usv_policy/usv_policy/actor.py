"""Load and run the trained TorchScript actors: the one loader of the evaluator and the nodes.

A model is two files side by side in the models directory: ``<role>.pt`` (TorchScript,
raw observation -> physical action) and ``<role>.json`` (metadata). :func:`load_actor`
checks the metadata against what the caller will feed (role, observation layout name,
version, fields and size, action names, units and bounds) and refuses a mismatch with an
:class:`ActorMetadataError` naming the file and the field. Section 4.4's copying rule:
every left follower runs ``left.pt``, every right follower ``right.pt``
(:func:`model_role`).
"""

import json
import math
import os
import warnings

import numpy as np
import torch
from torch import nn
from usv_formation import mdp

ROLES = ('leader', 'left', 'right')
METADATA_VERSION = 1
# The leader file's field for :func:`usv_formation.mdp.ease_out_of_turn`'s time (s), over which
# its turn rate ramps down to 0; files without it (a DDPG leader that chain tuning has not
# exported) are the paper's leader, which does not ease out.
EASE_OUT_FIELD = 'ease_out_s'
_ACTION_NAMES = {
    'leader': [('turn_rate', 'rad/s')],
    'left': [('acceleration', 'm/s^2'), ('turn_rate', 'rad/s')],
    'right': [('acceleration', 'm/s^2'), ('turn_rate', 'rad/s')],
}


class ActorMetadataError(ValueError):
    """A model file whose metadata does not match what it would be fed."""


def flatten_batch(obs: torch.Tensor) -> torch.Tensor:
    """Return observations ``(..., D)`` as one batch ``(B, D)``.

    The linear layers then see 2-D input: on ``(K, F, D)`` each layer would add two
    reshapes to an autograd graph, where a chain-tuning rollout runs 1080 layers per batch.
    """
    return obs.reshape(-1, obs.shape[-1])


def unflatten_batch(output: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
    """Return the ``(B, A)`` output of :func:`flatten_batch`'s batch in ``obs``'s leading shape."""
    shape = list(obs.shape[:-1])
    shape.append(output.shape[-1])
    return output.reshape(shape)


class ExportedActor(nn.Module):
    """Raw observation ``(D,)`` or ``(B, D)`` -> physical action, as shipped in TorchScript.

    ``obs_scale`` multiplies the observation (fixed input normalisation), ReLU hidden
    layers follow, and ``tanh`` times ``action_bound`` gives the action in physical units.
    """

    def __init__(self, weights, biases, obs_scale, action_bound):
        super().__init__()
        layers = []
        for i, (weight, bias) in enumerate(zip(weights, biases)):
            linear = nn.Linear(weight.shape[0], weight.shape[1])
            with torch.no_grad():
                linear.weight.copy_(weight.t())
                linear.bias.copy_(bias)
            layers.append(linear)
            if i < len(weights) - 1:
                layers.append(nn.ReLU())
        self.net = nn.Sequential(*layers)
        self.register_buffer('obs_scale', obs_scale.float())
        self.register_buffer('action_bound', action_bound.float())

    @classmethod
    def from_state_dict(cls, state):
        """Rebuild the module from the ``state_dict()`` of a saved one (e.g. a shipped file)."""
        linear = sorted({int(key.split('.')[1]) for key in state if key.startswith('net.')})
        return cls([state[f'net.{i}.weight'].t() for i in linear],
                   [state[f'net.{i}.bias'] for i in linear], state['obs_scale'],
                   state['action_bound'])

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Map raw observations to physical actions (same leading shape)."""
        return unflatten_batch(
            torch.tanh(self.net(flatten_batch(obs * self.obs_scale))) * self.action_bound, obs)


class PlanPredictor(nn.Module):
    """A follower's own turn commands at its next ``horizon`` samples, from its observation.

    The vessel behind it observes this prediction as its followed vessel's plan, as every
    follower observes the leader's. The last layer starts at zero: no plan, no change.
    """

    bound: float

    def __init__(self, obs_scale, horizon, bound, hidden=128):
        super().__init__()
        self.register_buffer('obs_scale', obs_scale.detach().clone().float())
        self.bound = float(bound)
        self.net = nn.Sequential(nn.Linear(len(obs_scale), hidden), nn.ReLU(),
                                 nn.Linear(hidden, hidden), nn.ReLU(),
                                 nn.Linear(hidden, horizon))
        nn.init.zeros_(self.net[-1].weight)
        nn.init.zeros_(self.net[-1].bias)

    @classmethod
    def from_state_dict(cls, state, bound):
        """Rebuild the module from the ``state_dict()`` of a saved one; ``bound`` in rad/s."""
        last = max(int(key.split('.')[1]) for key in state if key.startswith('net.'))
        predictor = cls(state['obs_scale'], state[f'net.{last}.bias'].numel(), bound,
                        state['net.0.bias'].numel())
        predictor.load_state_dict(state)
        return predictor

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Raw observations ``(..., D)`` -> predicted turn commands ``(..., horizon)``, rad/s."""
        return unflatten_batch(
            torch.tanh(self.net(flatten_batch(obs * self.obs_scale))) * self.bound, obs)


class PlanningActor(nn.Module):
    """An :class:`ExportedActor` with a :class:`PlanPredictor`: ``forward`` and ``plan``."""

    def __init__(self, actor, predictor):
        super().__init__()
        self.actor = actor
        self.predictor = predictor

    @classmethod
    def from_state_dict(cls, state, bound):
        """Rebuild the module from the ``state_dict()`` of a saved one; ``bound`` in rad/s."""
        actor, predictor = split_state_dict(state)
        return cls(ExportedActor.from_state_dict(actor),
                   PlanPredictor.from_state_dict(predictor, bound))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Map raw observations to physical actions, as :class:`ExportedActor`."""
        return self.actor(obs)

    @torch.jit.export
    def plan(self, obs: torch.Tensor) -> torch.Tensor:
        """Map raw observations to the vessel's predicted next turn commands, rad/s."""
        return self.predictor(obs)


def split_state_dict(state):
    """Return ``(actor, predictor)``: the tensors of a saved actor file's two parts.

    A :class:`PlanningActor` keeps them under ``actor.`` and ``predictor.``; an
    :class:`ExportedActor` is all actor, and its predictor part is empty.
    """
    if not any(key.startswith('predictor.') for key in state):
        return dict(state), {}
    return tuple({key[len(name) + 1:]: value for key, value in state.items()
                  if key.startswith(name + '.')} for name in ('actor', 'predictor'))


def model_role(vessel_role):
    """Model file role for a vessel of ``vessel_role`` (Section 4.4 copying rule)."""
    if vessel_role not in ROLES:
        raise ValueError(f'unknown vessel role {vessel_role!r}; known: {list(ROLES)}')
    return vessel_role


def expected_layout(role, follower_layout):
    """Observation layout a vessel of ``role`` is fed (followers: ``follower_layout``)."""
    return mdp.LEADER_LAYOUT if role == 'leader' else mdp.follower_layout(follower_layout)


def expected_bounds(role, limits):
    """Widest physical action bounds an actor of ``role`` may have under ``limits``."""
    if role == 'leader':
        return [limits.leader_turn_rate_max]
    return [limits.follower_accel_max, limits.follower_turn_rate_max]


class InvariantStack:
    """The Linear/ReLU/tanh stack of a model file's tensors: each row's bits whatever the batch.

    ``torch.addmm`` on a batch hands BLAS one matrix product, whose blocking (so the float32
    summation order, so the last bits of an action) depends on the batch size: on a 48-row
    batch some rows differ from the same observations run alone. ``torch.baddbmm`` with the
    weight broadcast over the batch runs one single-row product per row, the product a
    single observation gets from the shipped file's own ``forward``; a layer of one output
    (the leader's last) gets its bits from a matrix-vector product, which ``baddbmm`` does not
    reproduce, so it runs one ``addmv`` per row. A fleet host's batch thus gives every vessel
    the action its own policy node computes, bit for bit, and a single row what the shipped
    file gives (``tests/policy/test_batch_inference.py``). Plain torch calls, not
    TorchScript: for a single row the interpreter costs more than the calls it saves.
    """

    def __init__(self, state, bound):
        """``state``: ``obs_scale`` and ``net.<i>.weight`` / ``bias``; ``bound``: the output's."""
        linear = sorted({int(key.split('.')[1]) for key in state if key.startswith('net.')})
        self.layers = []
        for i in linear:
            weight = state[f'net.{i}.weight'].detach()
            bias = state[f'net.{i}.bias'].detach()
            if weight.shape[0] == 1:
                self.layers.append((True, weight, bias))
            else:
                # (1, in, out) view of the (out, in) weight: the layout the shipped forward
                # hands BLAS.
                self.layers.append((False, weight.t().unsqueeze(0), bias.reshape(1, 1, -1)))
        self.obs_scale = state['obs_scale'].detach()
        self.bound = torch.as_tensor(bound, dtype=torch.float32)

    def __call__(self, obs, scaled=None):
        """Raw observations ``(B, 1, D)`` float32 -> outputs ``(B, 1, out)`` float32.

        ``scaled``: ``obs`` times this stack's ``obs_scale``, if the caller has it already.
        """
        rows = obs.shape[0]
        hidden = obs * self.obs_scale if scaled is None else scaled
        last = len(self.layers) - 1
        for i, (single_output, weight, bias) in enumerate(self.layers):
            if single_output:
                hidden = torch.stack([torch.addmv(bias, weight, row) for row in hidden[:, 0]])
                hidden = hidden.unsqueeze(1)
            elif rows > 1:
                hidden = torch.baddbmm(bias.expand(rows, -1, -1), hidden,
                                       weight.expand(rows, -1, -1))
            else:
                hidden = torch.baddbmm(bias, hidden, weight)
            if i < last:
                hidden = torch.relu_(hidden)
        return torch.tanh_(hidden).mul_(self.bound)


class Actor:
    """A loaded, validated actor: ``actor(observation) -> physical action`` (numpy).

    The file's tensors run as :class:`InvariantStack` objects, so that a batch of
    observations gives each row the bits it gets alone.

    Attributes:
        role, path, metadata, layout (:class:`usv_formation.mdp.ObservationLayout`),
        module (the TorchScript module), action_max (each action's physical bound, from the
        validated metadata: the leader's may be tighter than its vessel limit), ease_out_s
        (the leader's: the ease-out time of its turns that its followers were tuned behind,
        :func:`usv_formation.mdp.ease_out_of_turn`; 0 without one, and for a follower).
    """

    def __init__(self, path, metadata, layout, module):
        self.path = path
        self.metadata = metadata
        self.role = metadata['role']
        self.layout = layout
        self.module = module
        self.action_max = [float(action['max']) for action in metadata['actions']]
        self.ease_out_s = float(metadata.get(EASE_OUT_FIELD, 0.0))
        actor, predictor = split_state_dict(module.state_dict())
        self._actor = InvariantStack(actor, actor['action_bound'])
        # A PlanPredictor's bound is a plain attribute of the scripted module, not a tensor.
        self._predictor = (InvariantStack(predictor, module.predictor.bound)
                           if predictor else None)
        # The predictor scales its input as the actor does (a copy of its scale): one
        # product serves both.
        self._shared_scale = (self._predictor is not None and torch.equal(
            self._predictor.obs_scale, self._actor.obs_scale))

    def check_against_module(self, rows=8):
        """Raise :class:`ActorMetadataError` unless the stacks compute the file's ``forward``.

        The stacks read the file's tensors; a module whose code is not the Linear/ReLU/tanh
        stack they assume (another exporter's) is refused rather than run wrongly.
        """
        probe = np.random.default_rng(0).normal(size=(rows, self.layout.size))
        obs = torch.from_numpy(probe.astype(np.float32))
        with torch.no_grad():
            expected = [self.module(obs).numpy()]
            if self._predictor is not None:
                expected.append(self.module.plan(obs).numpy())
        found = self.evaluate(probe, plan=self._predictor is not None)
        for name, want, got in zip(('forward', 'plan'), expected, found):
            if not np.allclose(got, want, rtol=1e-5, atol=1e-6):
                raise ActorMetadataError(
                    f'{self.path}: its {name} is not the Linear/ReLU/tanh stack of its '
                    'tensors that the loader runs')

    def __call__(self, observation):
        """``(D,)`` or ``(B, D)`` raw observation -> ``(A,)`` or ``(B, A)`` float64 action."""
        return self.evaluate(observation)[0]

    def plan(self, observation):
        """Return the vessel's predicted turn commands at its next samples (rad/s)."""
        return self.evaluate(observation, action=False, plan=True)[1]

    def evaluate(self, observation, action=True, plan=False):
        """Return ``(action, plan)`` float64 for ``(D,)`` or ``(B, D)`` raw observations.

        Each is ``None`` unless asked; one conversion of the observation serves both.
        """
        observation = np.asarray(observation, dtype=np.float32)
        if observation.shape[-1] != self.layout.size:
            raise ValueError(f'{self.path}: observation has {observation.shape[-1]} entries, '
                             f'layout {self.layout.name!r} has {self.layout.size}')
        if plan and self._predictor is None:
            raise ValueError(f'{self.path}: this model predicts no plan')
        rows = torch.from_numpy(observation.reshape(-1, 1, self.layout.size))
        scaled = rows * self._actor.obs_scale if action and plan and self._shared_scale else None
        shape = observation.shape[:-1]
        outputs = []
        for wanted, stack in ((action, self._actor), (plan, self._predictor)):
            if wanted:
                out = stack(rows, scaled).numpy().astype(np.float64)
                outputs.append(out.reshape(shape + out.shape[-1:]))
            else:
                outputs.append(None)
        return tuple(outputs)


def _mismatch(path, field, found, expected):
    return ActorMetadataError(f'{path}: metadata field {field!r} is {found!r}, '
                              f'but the caller feeds {expected!r}')


def validate_metadata(path, metadata, role, layout, bounds):
    """Raise :class:`ActorMetadataError` unless ``metadata`` matches the caller's feed."""
    if metadata.get('metadata_version') != METADATA_VERSION:
        raise _mismatch(path, 'metadata_version', metadata.get('metadata_version'),
                        METADATA_VERSION)
    if metadata.get('role') != role:
        raise _mismatch(path, 'role', metadata.get('role'), role)
    found = metadata.get('observation_layout') or {}
    wanted = layout.as_dict()
    for key in ('name', 'version', 'size', 'fields'):
        if found.get(key) != wanted[key]:
            raise _mismatch(path, f'observation_layout.{key}', found.get(key), wanted[key])
    actions = metadata.get('actions') or []
    names = _ACTION_NAMES[role]
    if [(a.get('name'), a.get('unit')) for a in actions] != names:
        raise _mismatch(path, 'actions', [(a.get('name'), a.get('unit')) for a in actions],
                        names)
    # A bound tighter than the vessel's is one the vessel can fly (a leader trained with a
    # turn-rate cap); a wider one would be clipped, so the actor would not act as trained.
    for action, bound in zip(actions, bounds):
        name = action['name']
        high = action.get('max', math.nan)
        if not 0.0 < high <= bound * (1.0 + 1e-6):
            raise _mismatch(path, f'actions.{name}.max', high, f'a value in (0, {bound:g}]')
        if not math.isclose(action.get('min', math.nan), -high, rel_tol=1e-6, abs_tol=1e-9):
            raise _mismatch(path, f'actions.{name}.min', action.get('min'), -high)
    if EASE_OUT_FIELD in metadata:
        ease = metadata[EASE_OUT_FIELD]
        if (role != 'leader' or isinstance(ease, bool) or not isinstance(ease, (int, float))
                or not 0.0 <= ease < math.inf):
            raise ActorMetadataError(f'{path}: metadata field {EASE_OUT_FIELD!r} is {ease!r}; '
                                     'it must be a finite number >= 0 (s), in a leader file')
    if layout.followed_plan_horizon:
        plan = metadata.get('plan_output') or {}
        wanted = {'horizon': layout.followed_plan_horizon, 'unit': 'rad/s'}
        found = {key: plan.get(key) for key in wanted}
        if found != wanted:
            raise _mismatch(path, 'plan_output', found, wanted)


def write_metadata(path, metadata):
    """Write a model's ``metadata`` to ``path`` as indented JSON with a final newline."""
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(metadata, stream, indent=2)
        stream.write('\n')


def load_actor(models_dir, role, follower_layout, limits):
    """Load ``<models_dir>/<role>.pt`` after validating ``<role>.json`` beside it.

    Args:
        models_dir: directory holding the model files.
        role: ``'leader'``, ``'left'`` or ``'right'`` (see :func:`model_role`).
        follower_layout: name of the follower observation layout the caller computes.
        limits: :class:`usv_formation.kinematics.VesselLimits` the actions must respect.

    Raises:
        FileNotFoundError: a file is missing.
        ActorMetadataError: the metadata does not match what the caller will feed.
    """
    role = model_role(role)
    path = os.path.join(models_dir, f'{role}.pt')
    meta_path = os.path.join(models_dir, f'{role}.json')
    for needed in (path, meta_path):
        if not os.path.isfile(needed):
            raise FileNotFoundError(f'model file {needed} not found')
    try:
        with open(meta_path, encoding='utf-8') as stream:
            metadata = json.load(stream)
    except json.JSONDecodeError as error:
        raise ActorMetadataError(f'{meta_path}: not valid JSON ({error})') from None
    if not isinstance(metadata, dict):
        raise ActorMetadataError(f'{meta_path}: expected a JSON object')
    layout = expected_layout(role, follower_layout)
    validate_metadata(meta_path, metadata, role, layout, expected_bounds(role, limits))
    with warnings.catch_warnings():
        # TorchScript is deprecated in torch 2.13; it is still the shipped model format.
        warnings.simplefilter('ignore', DeprecationWarning)
        module = torch.jit.load(path, map_location='cpu')
    module.eval()
    if layout.followed_plan_horizon and not hasattr(module, 'plan'):
        raise ActorMetadataError(f'{path}: layout {layout.name!r} needs a model that '
                                 'predicts its own turn commands (a plan method); this one '
                                 'has none')
    # One thread wherever an actor runs: a row's product gains nothing from more, and the
    # float32 summation order (so the last bits of an action) depends on the thread count;
    # with one thread the offline evaluator, the policy nodes and a fleet host's batches
    # are bit-identical.
    torch.set_num_threads(1)
    actor = Actor(path, metadata, layout, module)
    actor.check_against_module()
    return actor


def load_actors(models_dir, follower_layout, limits):
    """All three roles, keyed by role."""
    return {role: load_actor(models_dir, role, follower_layout, limits) for role in ROLES}
