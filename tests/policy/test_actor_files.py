"""The shipped TorchScript actors: loading, eager/scripted agreement, metadata refusal."""

import json
import os
import shutil

import numpy as np
import pytest
import torch
from usv_formation import kinematics, mdp
from usv_policy.actor import ActorMetadataError, ExportedActor, load_actor, ROLES

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MODELS = os.path.join(ROOT, 'models')
LIMITS = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))


def shipped_layout():
    with open(os.path.join(MODELS, 'left.json'), encoding='utf-8') as stream:
        return json.load(stream)['observation_layout']['name']


@pytest.mark.parametrize('role', ROLES)
def test_shipped_actor_loads_and_matches_eager(role):
    actor = load_actor(MODELS, role, shipped_layout(), LIMITS)
    eager = ExportedActor.from_state_dict(actor.module.state_dict())
    obs = torch.from_numpy(np.random.default_rng(0).normal(size=(256, actor.layout.size))
                           .astype(np.float32))
    with torch.no_grad():
        np.testing.assert_allclose(actor.module(obs).numpy(), eager(obs).numpy(),
                                   rtol=1e-5, atol=1e-6)
    single = actor(obs[0].numpy())
    assert single.shape == ((1,) if role == 'leader' else (2,))
    bound = np.array([m['max'] for m in actor.metadata['actions']])
    assert np.all(np.abs(actor(obs.numpy())) <= bound + 1e-6)


def test_shipped_metadata_is_complete():
    for role in ROLES:
        with open(os.path.join(MODELS, f'{role}.json'), encoding='utf-8') as stream:
            meta = json.load(stream)
        for key in ('role', 'observation_layout', 'actions', 'training_config', 'seed',
                    'git_commit', 'evaluation'):
            assert key in meta, (role, key)


@pytest.fixture
def model_copy(tmp_path):
    for role in ROLES:
        for ext in ('pt', 'json'):
            shutil.copy(os.path.join(MODELS, f'{role}.{ext}'), tmp_path)
    return tmp_path


def edit(path, change):
    with open(path, encoding='utf-8') as stream:
        meta = json.load(stream)
    change(meta)
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(meta, stream)


@pytest.mark.parametrize('field, change', [
    ('role', lambda m: m.update(role='right')),
    ('observation_layout.name', lambda m: m['observation_layout'].update(name='paper')),
    ('observation_layout.version', lambda m: m['observation_layout'].update(version=99)),
    ('observation_layout.size', lambda m: m['observation_layout'].update(size=3)),
    ('actions.turn_rate.max', lambda m: m['actions'][1].update(max=1.0)),
])
def test_metadata_mismatch_is_refused(model_copy, field, change):
    edit(model_copy / 'left.json', change)
    with pytest.raises(ActorMetadataError) as error:
        load_actor(str(model_copy), 'left', shipped_layout(), LIMITS)
    assert 'left.json' in str(error.value) and field in str(error.value)


def test_layout_other_than_the_models_is_refused():
    other = next(name for name in mdp.FOLLOWER_LAYOUTS if name != shipped_layout())
    with pytest.raises(ActorMetadataError, match='observation_layout.name'):
        load_actor(MODELS, 'right', other, LIMITS)


def test_wrong_observation_size_is_refused_at_call():
    actor = load_actor(MODELS, 'leader', shipped_layout(), LIMITS)
    with pytest.raises(ValueError, match='leader.pt'):
        actor(np.zeros(3))
