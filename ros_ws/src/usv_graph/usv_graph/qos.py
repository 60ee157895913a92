"""The QoS profile of every topic of the formation graph, and why it is that one."""

from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy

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
# Diagnostics are a 1 Hz health report: reliable so that every reader sees every level
# change, volatile since a status older than a second says nothing about now.
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
