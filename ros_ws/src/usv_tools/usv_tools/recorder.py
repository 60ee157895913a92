"""
Record topics into a rosbag2 bag (MCAP or sqlite3): our stand-in for ``ros2 bag record``.

Usage::

    ros2 run usv_tools recorder --ros-args -p output:=output/run1 -p all:=true
    ros2 run usv_tools recorder --ros-args -p output:=bag -p storage:=sqlite3 \
        -p "topics:=[/clock, /usv0/state, /usv0/cmd]" -p split_duration:=30.0

Every message is stored as the CDR bytes the subscription received (``raw=True``), with
its message definition and type hash, and with the QoS its publishers offer, so that
``ros2 bag info``/``play`` and Foxglove open the bag. A topic is subscribed as soon as a
publisher appears on the graph, which is polled, so ``all:=true`` picks up the topics of
vessels that join later. When every publisher of a topic is TRANSIENT_LOCAL (latched) the
subscription is too, and gets the last messages published before the recorder started.

The recorder logs the number of publishers each subscription has matched whenever it changes
(``<topic>: <n> matched publisher(s)``; :func:`matched_publishers` reads them back), and the
first message it records of each topic (``<topic>: first message recorded``;
:func:`topics_with_messages`). A node that sees a topic's publishers on the graph has not
necessarily been matched to the recorder yet, and a matched subscription does not mean that
the writer has matched it too (DDS discovery matches each side on its own; the writer's side
came up to 382 ms later here, while a classical lockstep run takes a sample every 11 ms):
only a message received does. Whoever starts a run after the recorder can wait for both lines.

SIGINT or SIGTERM: the node stops taking new work, drains what DDS has already delivered,
writes everything queued and closes the bag (metadata.yaml names every file). See
usv_tools.bag_writer for what a SIGKILL loses.
"""

from datetime import datetime
import re
import signal
import sys
import threading
import time

from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from usv_graph import diagnostics
from usv_graph.node_runner import end_process
from usv_graph.node_runner import init_ros
from usv_graph.node_runner import pin_threads_to_one_cpu
from usv_graph.parameters import refuse_unknown_overrides
from usv_tools.bag_types import BagTypestore
from usv_tools.bag_types import qos_from_rclpy
from usv_tools.bag_types import TypeNotFound
from usv_tools.bag_writer import SplitBagWriter
from usv_tools.bag_writer import STORAGES
from usv_tools.message_json import get_interface
from usv_tools.node_parameters import declare_read_only
from usv_tools.node_parameters import ParameterError

# After a stop signal, keep taking delivered messages until none arrived for this long.
DRAIN_QUIET_S = 0.3
DRAIN_LIMIT_S = 5.0
MATCHED_LOG = '{topic}: {count} matched publisher(s)'
_MATCHED_LINE = re.compile(r'\]: (\S+): (\d+) matched publisher\(s\)$', re.MULTILINE)
FIRST_MESSAGE_LOG = '{topic}: first message recorded'
_FIRST_MESSAGE_LINE = re.compile(r'\]: (\S+): first message recorded$', re.MULTILINE)


def matched_publishers(log_text):
    """Return ``{topic: count}`` from the newest matched-publisher lines of a recorder log."""
    return {topic: int(count) for topic, count in _MATCHED_LINE.findall(log_text)}


def topics_with_messages(log_text):
    """Return the set of topics a recorder log says it recorded a message of."""
    return set(_FIRST_MESSAGE_LINE.findall(log_text))


def subscription_qos(publisher_profiles, depth):
    """
    Return the QoS that matches every offered profile and loses as little as possible.

    Reliable unless a publisher is best effort (a reliable reader cannot match it);
    transient local only when every publisher is (so latched messages are received).
    """
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in publisher_profiles)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publisher_profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class RecorderNode(Node):
    """Subscribe (raw) to the selected topics and hand every message to a SplitBagWriter."""

    _declare = declare_read_only

    def __init__(self):
        super().__init__('recorder')
        output = self._declare('output', '', ParameterType.PARAMETER_STRING,
                               'Bag directory to create; empty: rosbag2_<date>-<time> here.')
        topics = self._declare('topics', [''], ParameterType.PARAMETER_STRING_ARRAY,
                               'Topics to record, e.g. [/clock, /usv0/state].')
        self.record_all = self._declare('all', False, ParameterType.PARAMETER_BOOL,
                                        'Record every topic, also those that appear later.')
        storage = self._declare('storage', 'mcap', ParameterType.PARAMETER_STRING,
                                "Storage plugin: 'mcap' (Jazzy's default) or 'sqlite3'.")
        split = self._declare('split_duration', 10.0, ParameterType.PARAMETER_DOUBLE,
                              'Start a new bag file after this many wall seconds (> 0); '
                              'bounds what a SIGKILL of the recorder loses.')
        self.depth = self._declare('qos_depth', 1000, ParameterType.PARAMETER_INTEGER,
                                   'Queue depth of every subscription, >= 1.')
        period = self._declare('discovery_period', 0.1, ParameterType.PARAMETER_DOUBLE,
                               'Seconds between polls of the graph for new topics (> 0).')
        refuse_unknown_overrides([self])  # before the bag directory is created

        self.topics = sorted({self.resolve_topic_name(t) for t in topics if t})
        if not self.record_all and not self.topics:
            raise ParameterError("give -p all:=true or -p 'topics:=[/a, /b]'")
        if storage not in STORAGES:
            raise ParameterError(f"invalid parameter 'storage' ('{storage}'): must be one of "
                                 f'{sorted(STORAGES)}')
        if not split > 0:
            raise ParameterError(f"invalid parameter 'split_duration' ({split}): must be > 0")
        if self.depth < 1:
            raise ParameterError(f"invalid parameter 'qos_depth' ({self.depth}): must be >= 1")
        if not period > 0:
            raise ParameterError(f"invalid parameter 'discovery_period' ({period}): must be > 0")
        output = output or datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
        try:
            self.writer = SplitBagWriter(output, storage, split)
        except (OSError, ValueError) as e:
            raise ParameterError(f"invalid parameter 'output' ('{output}'): {e}") from None
        self.output = output
        self.types = BagTypestore()
        self.subscriptions_by_topic = {}
        self.matched = {}
        self.topics_with_messages = set()
        self.skipped = set()
        self.received = 0
        self.get_logger().info(
            f"recording {'all topics' if self.record_all else self.topics} into '{output}' "
            f'({storage}, split every {split:g} s)')
        self._discover()
        self._timer = self.create_timer(period, self._discover)
        self._diagnostics = diagnostics.Diagnostics(self, self.diagnostic_statuses)

    def _discover(self):
        wanted = None if self.record_all else set(self.topics)
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subscriptions_by_topic or topic in self.skipped:
                continue
            if wanted is not None and topic not in wanted:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: the type is known, the QoS is not
            self._subscribe(topic, types, publishers)
        for topic, subscription in self.subscriptions_by_topic.items():
            count = subscription.get_publisher_count()
            if count != self.matched.get(topic):
                self.matched[topic] = count
                self.get_logger().info(MATCHED_LOG.format(topic=topic, count=count))

    def _subscribe(self, topic, types, publishers):
        if len(types) != 1:
            self.get_logger().error(f'not recording {topic}: several types {types}')
            self.skipped.add(topic)
            return
        msgtype = types[0]
        try:
            msg_class = get_interface(msgtype)
            msgdef, rihs01 = self.types.definition(msgtype)
        except (ValueError, TypeNotFound) as e:
            self.get_logger().error(f'not recording {topic}: {e}')
            self.skipped.add(topic)
            return
        offered = [str(p.topic_type_hash) for p in publishers]
        if any(h != rihs01 for h in offered):
            self.get_logger().warning(f'{topic}: publisher type hash {offered} differs from '
                                      f'the installed definition {rihs01}')
        profiles = [p.qos_profile for p in publishers]
        self.writer.add_topic(topic, msgtype, msgdef, rihs01,
                              [qos_from_rclpy(p) for p in profiles])
        qos = subscription_qos(profiles, self.depth)
        # No QoS event handlers (rclpy's defaults log incompatible QoS and types): the
        # executor adds every handler to its wait set again for each message it waits for,
        # two per subscription, at 100 vessels some 400 of them.
        self.subscriptions_by_topic[topic] = self.create_subscription(
            msg_class, topic, self._callback(topic), qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self.get_logger().info(
            f'subscribed to {topic} [{msgtype}] ({qos.reliability.name.lower()}, '
            f'{qos.durability.name.lower()})')

    def _callback(self, topic):
        def on_message(data, info):
            # rosbag2 stores the time DDS received the message, not when it was taken.
            self.writer.write(topic, info.get('received_timestamp') or time.time_ns(), data)
            self.received += 1
            if topic not in self.topics_with_messages:
                self.topics_with_messages.add(topic)
                self.get_logger().info(FIRST_MESSAGE_LOG.format(topic=topic))
        return on_message

    def stop_discovery(self):
        """Stop subscribing to new topics (before the final drain)."""
        self.destroy_timer(self._timer)

    def close(self):
        """Drop the subscriptions, close the bag; return the per-topic message counts."""
        for subscription in self.subscriptions_by_topic.values():
            self.destroy_subscription(subscription)
        return self.writer.close()

    def diagnostic_statuses(self, change, seconds):
        """``/diagnostics``: the bag, the topics and messages; WARN with topics it skips."""
        received = change('received', self.received)
        skipped = sorted(self.skipped)
        return [diagnostics.make_status(
            self, 'bag', diagnostics.WARN if skipped else diagnostics.OK,
            f'recording {len(self.subscriptions_by_topic)} topics into {self.output!r}'
            + (f'; not recording {skipped}' if skipped else ''),
            output=self.output, topics=len(self.subscriptions_by_topic),
            topics_with_messages=len(self.topics_with_messages), messages=self.received,
            messages_per_s=received / seconds if seconds > 0 else 0.0, skipped=skipped)]


def _spin_until_stopped(executor, node, stop):
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.1)
    node.stop_discovery()
    # DDS may hold messages it already delivered but the executor has not taken yet.
    deadline = time.monotonic() + DRAIN_LIMIT_S
    seen, quiet_since = node.received, time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - quiet_since < DRAIN_QUIET_S:
        executor.spin_once(timeout_sec=0.05)
        if node.received != seen:
            seen, quiet_since = node.received, time.monotonic()


def main(args=None):
    """Entry point of ``ros2 run usv_tools recorder``: record, then end the process."""
    end_process(record(args))


def record(args=None):
    """Run the recorder until SIGINT or SIGTERM; return the process exit code."""
    # Our own handlers: rclpy's would shut the context down before the queues are drained.
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    node = None
    executor = None
    code = 0
    try:
        init_ros(args, signal_handler_options=SignalHandlerOptions.NO)
        executor = SingleThreadedExecutor()
        node = RecorderNode()
        executor.add_node(node)
        _spin_until_stopped(executor, node, stop)
    except ParameterError as e:
        print(f'[recorder] error: {e}', file=sys.stderr, flush=True)
        code = 2
    finally:
        if node is not None:
            counts = node.close()
            node.get_logger().info(
                f"closed bag '{node.output}': {sum(counts.values())} messages on "
                f'{len(counts)} topics')
            executor.remove_node(node)
            pin_threads_to_one_cpu()
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    main()
