r"""``ros2 run usv_policy fleet``: many vessels' policy nodes in one process, one executor.

::

    ros2 run usv_policy fleet --ros-args -p formation:=params/formations/case3.yaml \\
        -p controller:=classical -p executor:=events

For large simulated fleets (rclpy composition): one :class:`usv_policy.policy_node.PolicyNode`
per vessel, each in its vessel's namespace (``/usv3/follower``), all spun by a single
executor: ``single`` (SingleThreadedExecutor, the default) or ``events``
(rclpy.experimental.EventsExecutor). The vessels are those of ``formation`` or the ids in
``vessel_ids`` (optionally with ``follow``, one entry per id, for vessels that join).
Per-vessel processes (``leader`` / ``follower``) remain the onboard deployment.
"""

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from usv_formation.formation import FormationError
from usv_formation.formation import LEADER
from usv_formation.formation import load_formation
from usv_policy.follower_node import FollowerNode
from usv_policy.leader_node import LeaderNode
from usv_sim import graph

EXECUTORS = ('single', 'events')
# Settings handed to every hosted policy node (see usv_policy.policy_node).
_FORWARDED = ('controller', 'models_dir', 'vessels', 'stale_after', 'pair_timeout')


class FleetNode(Node):
    """Reads the fleet's parameters and builds one policy node per vessel."""

    def __init__(self, **kwargs):
        super().__init__('fleet', **kwargs)
        params = graph.ValidatedParameters(self)
        declare = params.declare
        formation_file = declare('formation', '', 'Formation YAML whose vessels this process '
                                 'hosts.', read_only=True)
        declare('vessel_ids', [''], 'Vessel ids to host when no formation is given.',
                read_only=True)
        declare('follow', [''], 'Per vessel id: the vessel to follow when it joins (empty: '
                'it is in the roster already).', read_only=True)
        declare('executor', 'single', "'single' (SingleThreadedExecutor) or 'events' "
                '(rclpy.experimental.EventsExecutor).', read_only=True,
                check=graph.one_of(*EXECUTORS))
        declare('controller', 'ddpg', "'ddpg' or 'classical', for every vessel.",
                read_only=True)
        declare('models_dir', 'models', 'Models directory, for every vessel.', read_only=True)
        declare('vessels', 'params/vessels.yaml', 'Vessel limits file.', read_only=True)
        declare('stale_after', 1, 'See the policy node.', integer_range=(0, 1000))
        declare('pair_timeout', 0.25, 'See the policy node.', check=graph.positive,
                float_range=(0.001, 60.0))
        params.check_all()
        values = params.values
        self.executor_kind = values['executor']
        self.vessels = []
        if formation_file:
            try:
                formation = load_formation(graph.resolve_path(formation_file))
            except (OSError, FormationError) as error:
                raise graph.ParameterError(f"invalid parameter 'formation': {error}") from None
            self.vessels = [(v.id, v.role == LEADER, '') for v in formation.vessels]
        else:
            ids = [vid for vid in values['vessel_ids'] if vid]
            follow = list(values['follow']) + [''] * len(ids)
            for vid, followed in zip(ids, follow):
                error = graph.vessel_id_error(vid)
                if error:
                    raise graph.ParameterError(f"invalid parameter 'vessel_ids': {error}")
                self.vessels.append((vid, False, followed))
        if not self.vessels:
            raise graph.ParameterError("give 'formation' or 'vessel_ids'")
        self.forwarded = [Parameter(name, value=values[name]) for name in _FORWARDED]

    def make_policy_nodes(self):
        """One policy node per vessel, in its namespace."""
        nodes = []
        for vid, is_leader, follow in self.vessels:
            overrides = self.forwarded + [Parameter('vessel_id', value=vid)]
            if follow:
                overrides.append(Parameter('follow', value=follow))
            node_class = LeaderNode if is_leader else FollowerNode
            nodes.append(node_class(namespace=f'/{vid}', parameter_overrides=overrides))
        self.get_logger().info(f'hosting {len(nodes)} policy nodes on the '
                               f'{self.executor_kind} executor: {[v[0] for v in self.vessels]}')
        return nodes


def _executor(kind):
    if kind == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def main(args=None):
    """Entry point of ``ros2 run usv_policy fleet``; the Jazzy shutdown pattern."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.ALL)
    nodes = []
    code = 0
    try:
        fleet = FleetNode()
        nodes.append(fleet)
        nodes.extend(fleet.make_policy_nodes())
        executor = _executor(fleet.executor_kind)
        for node in nodes:
            executor.add_node(node)
        # EventsExecutor.spin() in rclpy 7.1.6 neither served these nodes nor returned on
        # shutdown here; spin_once in a loop does both, for either executor.
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except graph.ParameterError as error:
        print(f'{error}', file=sys.stderr)
        code = 1
    except Exception:
        # A callback interrupted by the shutdown fails on its next publish: not an error.
        if rclpy.ok():
            raise
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
