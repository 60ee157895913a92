"""What every node of the USV formation graph shares: names, QoS, conversions, parameters.

Topic names (see docs/node_graph.md): ``/<id>/state``, ``/<id>/cmd``, ``/<id>/assignment``,
``/formation/roster``, ``/formation/status``, ``/formation/alerts``, ``/sim/goal``,
``/sim/status`` and ``/clock``; services ``/formation/{join,leave,set_slot,set_formation}``
and ``/sim/{spawn,remove}``.
"""

import math
import os
from pathlib import Path
import re
import signal
import sys
import time

from builtin_interfaces.msg import Time
import numpy as np
from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.clock import Clock
from rclpy.clock import ClockType
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from usv_formation import kinematics
from usv_formation.formation import LEADER
from usv_formation.formation import LEFT_ROLE
from usv_formation.formation import RIGHT_ROLE
from usv_formation.geometry import slot_position
from usv_formation_msgs.msg import FormationAssignment
from usv_formation_msgs.msg import VesselState

# Every sample must reach every subscriber (a lost state or command would stall a lockstep
# step or count as a missed one), so data topics are reliable; depth 10 absorbs a burst of
# republished samples without blocking the publisher.
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
COMMAND_QOS = STATE_QOS
# Policy nodes publish their commands transient local (the simulator still reads them
# volatile, so it never sees an old one): a recorder whose subscription matches a new
# policy node only after its first command was sent still receives it from the history.
COMMAND_PUBLISHER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                   reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
# The manager compares the steps of all vessels' states to detect a silent one; a reader
# that drops its own backlog (KEEP_LAST 10 while it lags) would see false gaps, so it keeps
# every sample it has not processed yet (compatible with the publishers' profile).
BACKLOG_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
STATUS_QOS = STATE_QOS
# The manager publishes the status of step 0 once; transient local, as commands are, so that
# a recorder whose reader the status writer matches only afterwards still gets it.
STATUS_PUBLISHER_QOS = COMMAND_PUBLISHER_QOS
# State-like topics whose last value is what matters to a node that starts late.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Alerts are rare events; a late subscriber gets the last few.
ALERTS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

ROSTER_TOPIC = '/formation/roster'
FORMATION_STATUS_TOPIC = '/formation/status'
ALERTS_TOPIC = '/formation/alerts'
GOAL_TOPIC = '/sim/goal'
SIM_STATUS_TOPIC = '/sim/status'
CLOCK_TOPIC = '/clock'
JOIN_SERVICE = '/formation/join'
LEAVE_SERVICE = '/formation/leave'
SET_SLOT_SERVICE = '/formation/set_slot'
SET_FORMATION_SERVICE = '/formation/set_formation'
SPAWN_SERVICE = '/sim/spawn'
REMOVE_SERVICE = '/sim/remove'
START_SERVICE = '/sim/start'

ROLE_CODES = {LEADER: FormationAssignment.ROLE_LEADER,
              LEFT_ROLE: FormationAssignment.ROLE_LEFT,
              RIGHT_ROLE: FormationAssignment.ROLE_RIGHT}
ROLE_NAMES = {code: name for name, code in ROLE_CODES.items()}

_VESSEL_ID = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')
# Where params/ and models/ are found when a relative path does not exist below the cwd.
ROOT_ENV = 'USV_FORMATION_ROOT'


class ParameterError(ValueError):
    """A parameter value the node cannot start with; the message names the parameter."""


def state_topic(vessel_id):
    """``/<id>/state``."""
    return f'/{vessel_id}/state'


def command_topic(vessel_id):
    """``/<id>/cmd``."""
    return f'/{vessel_id}/cmd'


def assignment_topic(vessel_id):
    """``/<id>/assignment``."""
    return f'/{vessel_id}/assignment'


def vessel_id_error(vessel_id):
    """Why ``vessel_id`` cannot name a vessel (it becomes a topic namespace), or None."""
    if not isinstance(vessel_id, str) or not _VESSEL_ID.match(vessel_id):
        return (f'vessel id {vessel_id!r} must start with a letter and contain only letters, '
                'digits and underscores (it becomes the topic namespace /<id>/)')
    return None


def sim_time(step, sample_time):
    """Return the builtin_interfaces/Time of sample ``step`` (step * sample_time)."""
    nanoseconds = int(round(step * sample_time * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def state_message(vessel_id, step, state, sample_time):
    """Return the VesselState of ``state`` (``[x, y, speed, heading]``) at a step."""
    msg = VesselState(id=vessel_id, step=int(step), x=float(state[0]), y=float(state[1]),
                      speed=float(state[2]), heading=float(state[3]))
    msg.header.stamp = sim_time(step, sample_time)
    msg.header.frame_id = 'map'
    return msg


def state_array(msg):
    """Return ``[x, y, speed, heading]`` of a VesselState."""
    return np.array([msg.x, msg.y, msg.speed, msg.heading], dtype=float)


class StateSubscriptions:
    """Vessel state subscriptions of one process, one DDS reader per topic however many want it.

    Taking a message costs rclpy 0.075-0.23 ms of CPU (by the hour of our shared machine),
    once per reader; in a fleet host the leader's state alone is wanted by its own node and by
    each of its followers. A policy node subscribes through the instance it is given: its
    own (per-vessel process) or the fleet's, shared by every hosted node. The readers belong
    to the instance's node.
    """

    def __init__(self, node):
        self._node = node
        self._readers = {}

    def subscribe(self, vessel_id, callback):
        """Call ``callback(msg)`` with every state of ``vessel_id``; return the unsubscriber."""
        topic = state_topic(vessel_id)
        if topic not in self._readers:
            callbacks = []

            def dispatch(msg):
                # A copy: a callback may unsubscribe itself or another one.
                for each in tuple(callbacks):
                    each(msg)
            subscription = self._node.create_subscription(VesselState, topic, dispatch,
                                                          STATE_QOS)
            self._readers[topic] = (subscription, callbacks)
        subscription, callbacks = self._readers[topic]
        callbacks.append(callback)

        def unsubscribe():
            callbacks.remove(callback)
            if not callbacks:
                self._node.destroy_subscription(subscription)
                del self._readers[topic]
        return unsubscribe


def free_slot(followed, side, distance, angle, others, clearance):
    """Return a start state at a follower's slot, clear of the other vessels.

    The point at ``distance`` and ``angle`` from ``followed`` (``[x, y, speed, heading]``)
    on ``side`` is moved outwards in 5 m steps until it is at least ``clearance`` m from
    every position in ``others`` (``(M, 2)``); the vessel starts with the followed vessel's
    speed and heading, so that it is in its slot from the first sample.
    """
    others = np.asarray(others, dtype=float).reshape(-1, 2)
    for extra in np.arange(0.0, 500.0, 5.0):
        x, y = slot_position(followed[0], followed[1], followed[3], side, distance + extra,
                             angle)
        if not len(others) or np.hypot(*(others - [x, y]).T).min() >= clearance:
            break
    return np.array([x, y, followed[2], followed[3]], dtype=float)


def resolve_path(path):
    """Return the absolute path of ``path``: as given, below the cwd, or below the repository root.

    The repository root is ``$USV_FORMATION_ROOT`` if set, else the first directory above
    this module's real location (the source tree under colcon's --symlink-install, or the
    install tree otherwise) that holds the relative path; so ``params/vessels.yaml`` and
    ``models`` work from any working directory.
    """
    path = os.path.expanduser(str(path))
    if os.path.isabs(path) or os.path.exists(path):
        return os.path.abspath(path)
    roots = []
    if os.environ.get(ROOT_ENV):
        roots.append(Path(os.environ[ROOT_ENV]))
    roots.extend(Path(__file__).resolve().parents)
    for root in roots:
        candidate = root / path
        if candidate.exists():
            return str(candidate)
    return os.path.abspath(path)


def load_vessel_limits(path):
    """Return the :class:`VesselLimits` of the file named by a node's ``vessels`` parameter.

    ``path`` is looked up by :func:`resolve_path`. Raises :class:`ParameterError` naming the
    parameter when the file is missing or invalid.
    """
    try:
        return kinematics.VesselLimits.from_yaml(resolve_path(path))
    except (OSError, ValueError) as error:
        raise ParameterError(f"invalid parameter 'vessels': {error}") from None


def descriptor(description, read_only=False, float_range=None, integer_range=None):
    """Return a ParameterDescriptor; ranges are ``(low, high)`` and rclpy enforces them on set."""
    result = ParameterDescriptor(description=description, read_only=read_only)
    if float_range is not None:
        result.floating_point_range = [FloatingPointRange(
            from_value=float(float_range[0]), to_value=float(float_range[1]), step=0.0)]
    if integer_range is not None:
        result.integer_range = [IntegerRange(
            from_value=int(integer_range[0]), to_value=int(integer_range[1]), step=0)]
    return result


class ValidatedParameters:
    """Declares a node's parameters and refuses bad values at start and on set.

    ``checks`` maps a parameter name to ``check(value, values) -> reason or None``, where
    ``values`` holds every parameter's value after the change. A refused set keeps the old
    value and answers with the reason; ``on_change(names)`` runs after an accepted set.
    ``values`` is updated in place, so a node may keep a reference to it.
    """

    def __init__(self, node, on_change=None):
        self.node = node
        self.checks = {}
        self.on_change = on_change
        self.values = {}
        node.add_on_set_parameters_callback(self._on_set)

    def declare(self, name, default, description, check=None, **kwargs):
        """Declare ``name`` and return its value; ParameterError if it is invalid."""
        if check is not None:
            self.checks[name] = check
        try:
            value = self.node.declare_parameter(
                name, default, descriptor(description, **kwargs)).value
        except (ParameterException, TypeError, ValueError) as error:
            raise ParameterError(f'invalid parameter {name!r}: {error}') from None
        self.values[name] = value
        return value

    def check_all(self):
        """Run every check on the declared values; ParameterError on the first failure."""
        for name, check in self.checks.items():
            reason = check(self.values[name], self.values)
            if reason:
                raise ParameterError(f'invalid parameter {name!r} ({self.values[name]!r}): '
                                     f'{reason}')

    def _on_set(self, parameters):
        # Declaration sets parameters too; those are checked by check_all() instead.
        if any(p.name not in self.values for p in parameters):
            return SetParametersResult(successful=True)
        values = dict(self.values)
        values.update({p.name: p.value for p in parameters})
        for parameter in parameters:
            check = self.checks.get(parameter.name)
            reason = check(parameter.value, values) if check else None
            if reason:
                return SetParametersResult(
                    successful=False,
                    reason=f'{parameter.name} = {parameter.value!r} refused: {reason}')
        self.values.update(values)
        if self.on_change is not None:
            self.on_change({p.name for p in parameters})
        return SetParametersResult(successful=True)


def positive(value, _values=None):
    """Check: a finite number > 0."""
    if not math.isfinite(value) or value <= 0:
        return 'must be a finite number > 0'
    return None


def one_of(*choices):
    """Check factory: the value is one of ``choices``."""
    def check(value, _values=None):
        return None if value in choices else f'must be one of {list(choices)}'
    return check


def point_or_empty(value, _values=None):
    """Check: unset, ``[]`` or ``[x, y]`` with finite numbers."""
    if value is None or len(value) == 0:
        return None
    if len(value) != 2 or not all(math.isfinite(v) for v in value):
        return 'must be [x, y] in metres (two finite numbers) or [] for none'
    return None


def steady_timer(node, period, callback):
    """Create a wall-clock (steady) timer: independent of /clock even with use_sim_time."""
    return node.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def cli_parameter(args, name):
    """Return the value of ``-p name:=value`` among the ROS arguments of ``args``, or None.

    The policy nodes need the vessel id before the node exists, to put the node in the
    vessel's namespace (unique node names, hence unique parameter services).
    """
    args = list(sys.argv if args is None else args)
    inside = False
    for index, arg in enumerate(args):
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg in ('-p', '--param') and index + 1 < len(args):
            key, _, value = args[index + 1].partition(':=')
            if key == name:
                return value.strip().strip('\'"')
    return None


EXECUTORS = ('events', 'single')


def declare_executor(declare):
    """Declare the read-only ``executor`` parameter of a node that :func:`run_node` spins."""
    return declare('executor', 'events', "Executor of this process: 'events' "
                   '(rclpy.experimental.EventsExecutor, callbacks dispatched in C++) or '
                   "'single' (rclpy's SingleThreadedExecutor, which rebuilds its wait set in "
                   'Python for every callback and costs several times the CPU).',
                   read_only=True, check=one_of(*EXECUTORS))


def make_executor(kind):
    """Return a new executor of ``kind`` (one of :data:`EXECUTORS`)."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def pin_threads_to_one_cpu():
    """Move every thread of this process onto one of the CPUs it may use (Linux only).

    For the teardown: Fast DDS 2.14 (Jazzy's rmw_fastrtps_cpp) destroys a participant by
    waiting, in a loop that holds the lock between checks, until no discovery callback
    runs; a callback that has to take that lock to finish, woken on another busy core,
    can lose it to the loop for minutes (seen when every process of a graph stops at once).
    On the loop's CPU, the woken callback preempts the loop as it lets go of the lock.
    """
    if not hasattr(os, 'sched_setaffinity'):
        return
    cpu = min(os.sched_getaffinity(0))
    for thread_id in os.listdir('/proc/self/task'):
        try:
            os.sched_setaffinity(int(thread_id), {cpu})
        except OSError:  # the thread has ended since the listing
            pass


# Fast DDS repairs a lost sample when its writer's next heartbeat (every 3 s) reveals the gap.
DELIVERY_GRACE_S = 3.5


def wait_for_delivery(nodes, grace=DELIVERY_GRACE_S):
    """Wait until every matched reliable reader has every sample of the nodes' publishers.

    A node that stops right after its last publish (the simulator's final states, a policy
    node's last command) would otherwise take the repair of a sample lost on the way with
    it, and a recorder would miss that sample. Waits ``grace`` seconds at most in all;
    return the topics whose samples were not all acknowledged by then.
    """
    deadline = time.monotonic() + grace
    unacknowledged = []
    for node in nodes:
        for publisher in node.publishers:
            remaining = max(0.0, deadline - time.monotonic())
            if not publisher.wait_for_all_acked(Duration(seconds=remaining)):
                unacknowledged.append(publisher.topic_name)
    return unacknowledged


def run_node(make_nodes, args=None):
    """Run the node(s) built by ``make_nodes()`` on one executor: the Jazzy shutdown pattern.

    ``make_nodes`` returns a node or a list of nodes; the first one's ``executor``
    parameter (:func:`declare_executor`) picks the executor. SIGINT and SIGTERM end the spin
    between callbacks: exit code 0, no traceback. (rclpy's own handlers shut the context
    down at once, so a callback that is running fails on its next publish, and the
    EventsExecutor logs that as a fatal error with its stack.) A ParameterError at start is
    one line on stderr and exit code 1. The first node may carry a ``finished`` future (its
    result is the exit code) to end the spin itself. Before the nodes are destroyed, their
    reliable samples get :func:`wait_for_delivery`.
    """
    signals = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda received, _frame: signals.append(received))
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    executor = None
    code = 0
    try:
        made = make_nodes()
        nodes = made if isinstance(made, list) else [made]
        first = nodes[0]
        executor = make_executor(first.get_parameter('executor').value)
        for node in nodes:
            executor.add_node(node)
        finished = getattr(first, 'finished', None) or Future()
        # Python runs a signal's handler only when the executor returns to it, so the spin
        # goes in slices. Slices until ``finished`` rather than spin_once: one return to
        # Python per slice instead of per callback.
        while not signals and rclpy.ok() and not finished.done():
            executor.spin_until_future_complete(finished, timeout_sec=0.1)
        if finished.done():
            code = finished.result()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as error:
        print(f'{error}', file=sys.stderr)
        code = 1
    finally:
        # The executor lets go of the nodes' entities first, while nodes and context live;
        # else an EventsExecutor holds them until its garbage collection, after the shutdown.
        if executor is not None:
            executor.shutdown()
        unacknowledged = wait_for_delivery(nodes)
        if unacknowledged:
            nodes[0].get_logger().warning(
                f'stopping with samples not acknowledged by every reader on {unacknowledged}')
        pin_threads_to_one_cpu()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
