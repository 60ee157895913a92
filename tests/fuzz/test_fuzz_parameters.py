"""Node parameters set through the parameter services with every value, type and name.

Every set is accepted (the node then holds the value) or refused with a reason that names the
parameter (the node keeps the old value); the service never raises, and the node still works.
"""

import math

from fuzz_strategies import FAR_GOAL
from fuzz_strategies import send_command
from fuzz_strategies import wild_floats
from hypothesis import given
from hypothesis import strategies as st
import pytest

pytestmark = pytest.mark.ros

CASE1 = 'params/formations/case1.yaml'
ros_strings = st.text(alphabet=st.characters(blacklist_categories=('Cs',),
                                             blacklist_characters='\x00'), max_size=20)
int64 = st.integers(-2 ** 63, 2 ** 63 - 1)


@st.composite
def parameter_values(draw, own_type=None):
    """Draw an rcl_interfaces ParameterValue of any type code; ``own_type`` weighted in."""
    from rcl_interfaces.msg import ParameterValue

    codes = st.one_of(st.integers(0, 9), st.integers(0, 255))
    code = draw(codes if own_type is None else st.one_of(st.just(own_type), codes))
    value = ParameterValue(type=code)
    field = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
             5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
             8: 'double_array_value', 9: 'string_array_value'}.get(code)
    strategy = {'bool_value': st.booleans(), 'integer_value': int64,
                'double_value': wild_floats, 'string_value': ros_strings,
                'byte_array_value': st.lists(st.binary(min_size=1, max_size=1), max_size=4),
                'bool_array_value': st.lists(st.booleans(), max_size=4),
                'integer_array_value': st.lists(int64, max_size=4),
                'double_array_value': st.lists(wild_floats, max_size=4),
                'string_array_value': st.lists(ros_strings, max_size=3)}.get(field)
    if strategy is not None:
        setattr(value, field, draw(strategy))
    return value


def service(node, name):
    """Return the callback of the node's parameter service ``name``, as the executor calls it."""
    # rclpy names them relative to the node's namespace.
    return next(s for s in node.services if s.srv_name == f'{node.get_name()}/{name}')


def plain(value):
    return list(value) if isinstance(value, (list, tuple)) or hasattr(value, 'tolist') else value


def same(a, b):
    a, b = plain(a), plain(b)
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b


@pytest.fixture(scope='module')
def nodes(make_node):
    """Build the simulator, the manager and a follower node, each with a still-works probe."""
    from usv_formation_msgs.msg import VesselState
    from usv_manager.manager import ManagerNode
    from usv_policy.follower_node import FollowerNode
    from usv_sim.simulator import SimulatorNode

    sim = make_node(SimulatorNode, formation=CASE1, goal=FAR_GOAL, max_steps=10_000_000)
    manager = make_node(ManagerNode, formation=CASE1)
    follower = make_node(FollowerNode, namespace='/usv1', vessel_id='usv1',
                         controller='classical')
    roster = manager_roster(manager)
    follower._on_roster(roster)

    def sim_works():
        # A set of max_steps or goal_tolerance may end the run; until then every answered
        # step advances.
        step = sim.step
        for vid in list(sim.vessels):
            send_command(sim, vid, command(vid, step))
        assert sim.step == step + 1 or (sim.done and sim.reason)
        assert sim.status().step == sim.step

    def manager_works():
        from usv_formation_msgs.srv import JoinFormation

        reason, formation, _ = manager._plan_join(JoinFormation.Request(follow='usv1', role=255))
        assert not reason and formation is not None

    def follower_works():
        step = follower.answered + 1
        for vid in ('usv1', 'usv0'):
            state = VesselState(id=vid, step=step, x=250.0, y=250.0, speed=5.0, heading=1.5)
            (follower._on_own_state if vid == 'usv1' else follower._on_followed_state)(state)
        assert follower.answered == step

    return [(sim, sim_works), (manager, manager_works), (follower, follower_works)]


def manager_roster(manager):
    from usv_formation_msgs.msg import FormationRoster

    return FormationRoster(revision=1, assignments=[
        manager._assignment(spec) for spec in manager.formation.vessels])


def command(vid, step):
    from usv_formation_msgs.msg import VesselCommand

    return VesselCommand(id=vid, step=step, acceleration=0.0, turn_rate=0.0)


@given(data=st.data())
def test_a_set_is_accepted_or_refused_naming_the_parameter(nodes, data):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.srv import SetParameters
    from rcl_interfaces.srv import SetParametersAtomically
    from rclpy.parameter import Parameter

    node, works = data.draw(st.sampled_from(nodes))
    declared = sorted(node.list_parameters([], 0).names)
    names = data.draw(st.lists(st.one_of(st.sampled_from(declared), ros_strings),
                               min_size=1, max_size=3))
    request_parameters = [ParameterMsg(name=name, value=data.draw(parameter_values(
        node.get_parameter_or(name).type_.value if name in declared else None)))
        for name in names]
    before = {name: node.get_parameter_or(name).value for name in declared}
    atomic = data.draw(st.booleans())
    if atomic:
        response = service(node, 'set_parameters_atomically').callback(
            SetParametersAtomically.Request(parameters=request_parameters),
            SetParametersAtomically.Response())
        results = [response.result]
    else:
        response = service(node, 'set_parameters').callback(
            SetParameters.Request(parameters=request_parameters), SetParameters.Response())
        results = response.results
        assert len(results) == len(names)
    for index, result in enumerate(results):
        sent = names if atomic else [names[index]]
        if not result.successful:
            assert any(name in result.reason or repr(name) in result.reason
                       for name in sent), (sent, result.reason)
    # Declared parameters hold either their old value or the value of an accepted set.
    accepted = {}
    for index, result in enumerate(results):
        sent = request_parameters if atomic else [request_parameters[index]]
        if result.successful:
            accepted.update({p.name: Parameter.from_parameter_msg(p).value for p in sent})
    after = sorted(node.list_parameters([], 0).names)
    assert after == declared  # nothing declared or undeclared by a set
    for name in declared:
        expected = accepted.get(name, before[name])
        assert same(node.get_parameter_or(name).value, expected), name
    if hasattr(node, 'params'):
        values = node.params if isinstance(node.params, dict) else node.params.values
        for name, value in values.items():
            assert same(value, node.get_parameter_or(name).value), name
    works()
