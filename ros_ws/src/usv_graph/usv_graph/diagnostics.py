"""``/diagnostics``: every node's health once a wall second, as ROS 2 monitors read it.

A node hands :class:`Diagnostics` a function that returns its ``DiagnosticStatus`` list; a
steady (wall-clock) timer calls it every second and publishes the list as one
``diagnostic_msgs/DiagnosticArray`` on :data:`usv_graph.topics.DIAGNOSTICS_TOPIC`, the topic
and message rqt_robot_monitor and Foxglove's diagnostics panels read. Names follow
diagnostic_updater's ``'<node>: <what>'``, the node named with its namespace (``usv3/follower:
policy``) since several vessels run nodes of the same name; ``hardware_id`` is the vessel id
where a status is about one vessel. The function reads counters the node keeps anyway, so
diagnostics add no work per sample; :class:`Changes` turns those counters into per-second
figures.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from diagnostic_msgs.msg import KeyValue
from usv_graph.node_runner import steady_timer
from usv_graph.qos import DIAGNOSTICS_QOS
from usv_graph.topics import DIAGNOSTICS_TOPIC

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', DiagnosticStatus.STALE: 'STALE'}
PERIOD_S = 1.0


def node_label(node):
    """Return the node's name with its namespace and no leading slash (``usv3/follower``)."""
    return node.get_fully_qualified_name().lstrip('/')


def _text(value):
    if isinstance(value, float):
        return f'{value:.6g}'
    if isinstance(value, (list, tuple, set, frozenset)):
        return ','.join(str(v) for v in value)
    return str(value)


def make_status(node, what, level, message, hardware_id='', **values):
    """Return a ``DiagnosticStatus`` named ``'<node>: <what>'``, ``values`` its KeyValues."""
    return DiagnosticStatus(level=level, name=f'{node_label(node)}: {what}', message=message,
                            hardware_id=hardware_id,
                            values=[KeyValue(key=key, value=_text(value))
                                    for key, value in values.items()])


class Changes:
    """How much each counter grew since the previous reading (one reading per second).

    A counter that went down was started afresh (a new simulator run, a vessel that rejoined
    under its id), so its whole value is the change.
    """

    def __init__(self):
        self._last = {}

    def __call__(self, key, value):
        last = self._last.get(key, 0)
        self._last[key] = value
        return value - last if value >= last else value


class Diagnostics:
    """Publish ``statuses(change, seconds)`` on ``/diagnostics`` every ``period`` wall s.

    ``change`` is the node's :class:`Changes` and ``seconds`` the wall time since the
    previous report, for rates.
    """

    def __init__(self, node, statuses, period=PERIOD_S):
        self._node = node
        self._statuses = statuses
        self._change = Changes()
        self._last = time.monotonic()
        self._publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                                DIAGNOSTICS_QOS)
        self._timer = steady_timer(node, period, self.publish)

    def publish(self):
        """Publish the node's statuses now, stamped with the node's clock (ROS time)."""
        now = time.monotonic()
        seconds, self._last = now - self._last, now
        msg = DiagnosticArray(status=list(self._statuses(self._change, seconds)))
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._publisher.publish(msg)
