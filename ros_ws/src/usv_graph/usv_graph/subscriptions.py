"""Readers shared by the nodes of one process: vessel states, the sample period, the roster."""

from std_msgs.msg import Float64
from usv_formation_msgs.msg import FormationRoster
from usv_formation_msgs.msg import VesselState
from usv_graph.qos import LATCHED_QOS
from usv_graph.qos import STATE_QOS
from usv_graph.topics import ROSTER_TOPIC
from usv_graph.topics import SAMPLE_PERIOD_TOPIC
from usv_graph.topics import state_topic


class SharedSubscriptions:
    """Subscriptions of one process, one DDS reader per topic however many nodes want it.

    Taking a message costs rclpy 0.075-0.23 ms of CPU (by the hour of our shared machine),
    once per reader; in a fleet host the leader's state alone is wanted by its own node and by
    each of its followers. A policy node subscribes through the instance it is given: its
    own (per-vessel process) or the fleet's, shared by every hosted node. The readers belong
    to the instance's node. A callback added to a reader that has a message already gets the
    newest one at once: a hosted node that starts to follow a vessel in the middle of a sample
    has that vessel's state of the sample, as a reader of its own would only at the next.
    """

    def __init__(self, node):
        self._node = node
        self._readers = {}

    def state(self, vessel_id, callback):
        """Call ``callback(msg)`` with every state of ``vessel_id``; return the unsubscriber."""
        return self._subscribe(VesselState, state_topic(vessel_id), STATE_QOS, callback)

    def sample_period(self, callback):
        """Call ``callback(seconds)`` with each ``/sim/sample_period``; return the unsubscriber."""
        return self._subscribe(Float64, SAMPLE_PERIOD_TOPIC, LATCHED_QOS,
                               lambda msg: callback(msg.data))

    def roster(self, callback):
        """Call ``callback(msg)`` with each latched roster; return the unsubscriber."""
        return self._subscribe(FormationRoster, ROSTER_TOPIC, LATCHED_QOS, callback)

    def _subscribe(self, msg_type, topic, qos, callback):
        if topic not in self._readers:
            callbacks = []
            last = []

            def dispatch(msg):
                last[:] = [msg]
                # A copy: a callback may unsubscribe itself or another one.
                for each in tuple(callbacks):
                    each(msg)
            subscription = self._node.create_subscription(msg_type, topic, dispatch, qos)
            self._readers[topic] = (subscription, callbacks, last)
        subscription, callbacks, last = self._readers[topic]
        callbacks.append(callback)
        for msg in last:
            callback(msg)

        def unsubscribe():
            callbacks.remove(callback)
            if not callbacks:
                self._node.destroy_subscription(subscription)
                del self._readers[topic]
        return unsubscribe
