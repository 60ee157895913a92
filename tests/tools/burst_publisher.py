"""
Test helper: publish a latched roster, then COUNT states and commands on each of VESSELS.

Usage: python burst_publisher.py VESSELS COUNT [PERIOD_S [WAIT_FOR]]

Waits until every topic (or each of the comma-separated topics WAIT_FOR) has a subscriber
(the recorder), publishes step 0..COUNT-1 on
/<id>/state and /<id>/cmd for usv0..usv<VESSELS-1>, waits until every message is
acknowledged, prints 'published <n> messages' and stays up until SIGINT or SIGTERM. Prints
'halfway' after half of the steps.
"""

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from usv_formation_msgs.msg import FormationAssignment
from usv_formation_msgs.msg import FormationRoster
from usv_formation_msgs.msg import VesselCommand
from usv_formation_msgs.msg import VesselState

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
DATA = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.VOLATILE)


def main():
    vessels, count = int(sys.argv[1]), int(sys.argv[2])
    period = float(sys.argv[3]) if len(sys.argv) > 3 else 0.0
    wait_for = sys.argv[4].split(',') if len(sys.argv) > 4 else None
    rclpy.init(signal_handler_options=SignalHandlerOptions.ALL)
    node = rclpy.create_node('burst_publisher')
    try:
        roster = node.create_publisher(FormationRoster, '/formation/roster', LATCHED)
        roster.publish(FormationRoster(revision=1, assignments=[
            FormationAssignment(id=f'usv{i}', role=0 if i == 0 else 1) for i in range(vessels)]))
        publishers = []
        for i in range(vessels):
            publishers.append((f'usv{i}',
                               node.create_publisher(VesselState, f'/usv{i}/state', DATA),
                               node.create_publisher(VesselCommand, f'/usv{i}/cmd', DATA)))
        everything = [roster] + [p for _, state, cmd in publishers for p in (state, cmd)]
        awaited = [p for p in everything if wait_for is None or p.topic_name in wait_for]
        while any(p.get_subscription_count() == 0 for p in awaited):
            rclpy.spin_once(node, timeout_sec=0.05)
        for step in range(count):
            for vessel_id, state, cmd in publishers:
                state.publish(VesselState(id=vessel_id, step=step, x=float(step)))
                cmd.publish(VesselCommand(id=vessel_id, step=step, safe_fallback=step % 7 == 0))
            if step == count // 2:
                print('halfway', flush=True)
            if period:
                time.sleep(period)
        for publisher in everything:
            publisher.wait_for_all_acked()
        print(f'published {1 + 2 * vessels * count} messages', flush=True)
        while True:
            rclpy.spin_once(node, timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
