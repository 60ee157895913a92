"""Service requests of every shape to an in-process manager and simulator, called directly.

Each request is accepted or refused with a reason, never an exception; after every call the
manager's roster passes the core's validation and the simulator's vessels have finite states.
"""

import math

from fuzz_strategies import any_ids
from fuzz_strategies import FAR_GOAL
from fuzz_strategies import formation_mappings
from fuzz_strategies import send_command
from fuzz_strategies import wild_floats
from fuzz_strategies import yaml_values
from hypothesis import given
from hypothesis import strategies as st
import pytest
from usv_formation.formation import load_formation
from usv_formation.formation import make_formation
from usv_formation.formation import parse_formation
import yaml

pytestmark = pytest.mark.ros

CASE2 = 'params/formations/case2.yaml'
roles = st.one_of(st.sampled_from([0, 1, 2, 255]), st.integers(0, 255))


@pytest.fixture(scope='module')
def manager(make_node):
    from usv_manager.manager import ManagerNode

    return make_node(ManagerNode, formation=CASE2)


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    """Paths set_formation may be given: binary, not UTF-8, a directory, missing, valid."""
    root = tmp_path_factory.mktemp('set_formation')
    (root / 'binary.yaml').write_bytes(bytes(range(256)))
    (root / 'latin1.yaml').write_bytes('name: caf\u00e9\n'.encode('latin-1'))
    (root / 'list.yaml').write_text('- 1\n- 2\n')
    (root / 'deep.yaml').write_text('[' * 5000)
    return [str(root / name) for name in ('binary.yaml', 'latin1.yaml', 'list.yaml',
                                          'deep.yaml', 'missing.yaml')] + [
        str(root), f'{root}/a\x00b', '', CASE2, 'params/formations/case1.yaml', '/dev/null']


def reset(manager):
    """Give the manager the state it starts with (roster of its file, ids, no losses)."""
    start = load_formation(CASE2)
    manager.used_ids = set(start.ids)
    manager.gone = {}
    manager.latest = {}
    manager._apply(start, 'reset')


def assert_roster_valid(manager):
    formation = manager.formation
    assert formation is not None
    assert make_formation(formation.name, formation.vessels, formation.goal) == formation
    assert parse_formation(formation.to_mapping(), 'roster').ids == formation.ids
    assert set(formation.ids) <= manager.used_ids
    assert all(math.isfinite(v) for v in formation.initial_state().ravel())


@st.composite
def manager_calls(draw, members, files):
    from usv_formation_msgs.srv import JoinFormation
    from usv_formation_msgs.srv import LeaveFormation
    from usv_formation_msgs.srv import SetFormation
    from usv_formation_msgs.srv import SetSlot

    ids = st.one_of(st.sampled_from(members), any_ids)
    distances = st.one_of(wild_floats, st.floats(0.0, 200.0))
    angles = st.one_of(wild_floats, st.floats(0.0, math.pi))
    kind = draw(st.sampled_from(['join', 'leave', 'set_slot', 'set_formation']))
    if kind == 'join':
        return kind, JoinFormation.Request(
            id=draw(st.one_of(st.just(''), any_ids)), follow=draw(ids), role=draw(roles),
            distance=draw(distances), angle=draw(angles), spawn=draw(st.booleans()))
    if kind == 'leave':
        return kind, LeaveFormation.Request(id=draw(ids))
    if kind == 'set_slot':
        return kind, SetSlot.Request(id=draw(ids), distance=draw(distances),
                                     angle=draw(angles))
    text = draw(st.one_of(
        formation_mappings(ids=members).map(yaml.safe_dump),
        formation_mappings().map(yaml.safe_dump),
        yaml_values.map(yaml.safe_dump), st.text(max_size=100),
        st.integers(1, 5000).map(lambda depth: '{a: ' * depth)))
    if draw(st.booleans()):
        return kind, SetFormation.Request(formation_yaml=text)
    return kind, SetFormation.Request(path=draw(st.sampled_from(files)))


@given(data=st.data())
def test_manager_requests_keep_the_roster_valid(manager, files, data):
    from usv_formation_msgs.srv import JoinFormation
    from usv_formation_msgs.srv import LeaveFormation
    from usv_formation_msgs.srv import SetFormation
    from usv_formation_msgs.srv import SetSlot

    services = {'join': (manager._on_join, JoinFormation),
                'leave': (manager._on_leave, LeaveFormation),
                'set_slot': (manager._on_set_slot, SetSlot),
                'set_formation': (manager._on_set_formation, SetFormation)}
    reset(manager)
    for _ in range(data.draw(st.integers(1, 6))):
        kind, request = data.draw(manager_calls(manager._members(), files))
        before = manager.formation
        callback, service_type = services[kind]
        response = callback(request, service_type.Response())
        assert isinstance(response, service_type.Response)
        if not response.accepted:
            assert response.reason
            assert manager.formation == before
        elif kind == 'join':
            assert response.assignment.id in manager.formation.ids
        elif kind == 'leave':
            assert request.id not in manager.formation.ids
        assert_roster_valid(manager)


@pytest.fixture(scope='module')
def simulator(make_node):
    from usv_sim.simulator import SimulatorNode

    sim = make_node(SimulatorNode, formation=CASE2, goal=FAR_GOAL, max_steps=10_000_000)
    return sim, {vid: (v.role, v.state.copy()) for vid, v in sim.vessels.items()}


def reset_simulator(sim, initial):
    """Drop the vessels the previous example spawned or removed; simulate the initial ones."""
    for vid in list(sim.vessels):
        vessel = sim.vessels[vid]
        if vid not in initial or not vessel.active:
            sim.destroy_publisher(vessel.publisher)
            if vessel.reader is not None:
                vessel.reader.destroy()
            del sim.vessels[vid]
    for vid, (role, state) in initial.items():
        if vid not in sim.vessels:
            sim._add_vessel(vid, role, state)
    sim.roster = {}


@st.composite
def assignments(draw, ids):
    from usv_formation_msgs.msg import FormationAssignment

    return FormationAssignment(id=draw(ids), role=draw(roles), follow=draw(ids),
                               distance=draw(wild_floats), angle=draw(wild_floats))


@given(data=st.data())
def test_simulator_spawn_and_remove_keep_every_state_finite(simulator, data):
    from usv_formation_msgs.msg import FormationRoster
    from usv_formation_msgs.msg import VesselCommand
    from usv_formation_msgs.srv import RemoveVessel
    from usv_formation_msgs.srv import SpawnVessel

    sim, initial = simulator
    reset_simulator(sim, initial)
    assert not sim.done  # a finished run would refuse every spawn
    ids = st.one_of(st.sampled_from(sorted(initial) + ['usv7', 'usv8']), any_ids)
    sim._on_roster(FormationRoster(assignments=data.draw(
        st.lists(assignments(ids), max_size=4))))
    for _ in range(data.draw(st.integers(1, 6))):
        if data.draw(st.booleans()):
            roster_ids = sorted(sim.roster) or ['usv7']
            request = SpawnVessel.Request(
                id=data.draw(st.one_of(st.sampled_from(roster_ids), ids)),
                has_pose=data.draw(st.booleans()), x=data.draw(wild_floats),
                y=data.draw(wild_floats), heading=data.draw(wild_floats),
                speed=data.draw(wild_floats))
            response = sim._on_spawn(request, SpawnVessel.Response())
            assert response.success or response.reason
            if response.success:
                assert request.id in sim.vessels
        else:
            response = sim._on_remove(RemoveVessel.Request(id=data.draw(ids)),
                                      RemoveVessel.Response())
            assert response.success or response.reason
        for vessel in sim._active():
            assert all(math.isfinite(v) for v in vessel.state), (vessel.id, vessel.state)
    # Every vessel answers: the step advances and every state stays finite.
    step = sim.step
    for vessel in sim._active():
        send_command(sim, vessel.id, VesselCommand(id=vessel.id, step=step))
    assert sim.step == step + 1 or not sim._active() or sim.done
    for vessel in sim._active():
        assert all(math.isfinite(v) for v in vessel.state), (vessel.id, vessel.state)
