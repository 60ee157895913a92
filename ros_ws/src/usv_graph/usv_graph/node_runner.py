"""Running the nodes of one process: executor, wall-clock timers, the Jazzy shutdown pattern.

:func:`run_node` is every node executable's ``main``: it spins the nodes until SIGINT or
SIGTERM (or a node's own ``finished`` future), delivers their last reliable samples, destroys
them, shuts the context down and ends the process with the exit code.
"""

import contextlib
import ctypes
import os
import signal
import sys
import time

import rclpy
from rclpy.clock import Clock
from rclpy.clock import ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from usv_graph import dds
from usv_graph.parameters import one_of
from usv_graph.parameters import ParameterError
from usv_graph.parameters import refuse_unknown_overrides

EXECUTORS = ('events', 'single')
# Three heartbeats (of 0.5 s, usv_graph/fastdds_profile.xml): time to acknowledge the last
# samples or to repair one that was lost.
DELIVERY_GRACE_S = 1.5


def declare_executor(declare):
    """Declare the read-only ``executor`` parameter of a node that :func:`run_node` spins."""
    return declare('executor', 'events', "Executor of this process: 'events' "
                   '(rclpy.experimental.EventsExecutor, callbacks dispatched in C++) or '
                   "'single' (rclpy's SingleThreadedExecutor, which rebuilds its wait set in "
                   'Python for every callback and costs several times the CPU).',
                   read_only=True, check=one_of(*EXECUTORS))


def init_ros(args=None, **kwargs):
    """``rclpy.init`` with usv_graph's Fast DDS profile; ParameterError for bad ROS arguments.

    The profile (:func:`usv_graph.dds.configure`: discovery peers, participant lease, the
    writers' heartbeat period) is used unless ``FASTRTPS_DEFAULT_PROFILES_FILE`` names one of
    the user's own. ParameterError (one line) is for ROS arguments rcl cannot parse, and for
    a malformed ``USV_DDS_PEERS`` or ``ROS_DOMAIN_ID``.

    rcl knows no ``--help`` among ``--ros-args`` and refuses a malformed ``-p`` or a
    missing params file; rclpy raises either as a pybind11 exception with a traceback.
    """
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    # Read when the process's first participant is created; a profile of the user's own wins.
    dds.configure(domain_id=kwargs.get('domain_id'))
    try:
        rclpy.init(args=args, **kwargs)
    except _rclpy.UnknownROSArgsError as error:
        program = os.path.basename((sys.argv if args is None else args)[0])
        raise ParameterError(
            f'unknown ROS argument(s) {error}; usage: ros2 run <package> {program} '
            '[--ros-args [-p name:=value]... [--params-file FILE]] (parameters: '
            'docs/node_graph.md)') from None
    except _rclpy.RCLError as error:
        # Drop rcl's source locations (', at /project/src/...').
        raise ParameterError(f'invalid ROS arguments: {str(error).split(", at ")[0]}') from None


def make_executor(kind):
    """Return a new executor of ``kind`` (one of :data:`EXECUTORS`)."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def steady_timer(node, period, callback):
    """Create a wall-clock (steady) timer: independent of /clock even with use_sim_time."""
    return node.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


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


def spin_nodes(make_nodes, args=None):
    """Spin the node(s) built by ``make_nodes()`` on one executor; return the exit code.

    ``make_nodes`` returns a node or a list of nodes; the first one's ``executor``
    parameter (:func:`declare_executor`) picks the executor. SIGINT and SIGTERM end the spin
    between callbacks: exit code 0, no traceback. (rclpy's own handlers shut the context
    down at once, so a callback that is running fails on its next publish, and the
    EventsExecutor logs that as a fatal error with its stack.) A ParameterError at start is
    one line on stderr and exit code 2 (a usage error, as with argparse). The first node may
    carry a ``finished`` future (its result is the exit code) to end the spin itself. Before
    the nodes are destroyed, their reliable samples get :func:`wait_for_delivery`; then the
    context is shut down.
    """
    signals = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda received, _frame: signals.append(received))
    nodes = []
    executor = None
    code = 0
    try:
        init_ros(args, signal_handler_options=SignalHandlerOptions.NO)
        made = make_nodes()
        nodes = made if isinstance(made, list) else [made]
        refuse_unknown_overrides(nodes)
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
        code = 2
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


def end_process(code):
    """Flush stdout and stderr (Python's and C's) and end the process with ``code`` at once.

    What the process owns is released by then (nodes, their DDS participant, the context);
    what is left is the interpreter's own teardown of every loaded module, which costs a
    policy process (torch, numpy, rclpy) about 0.6 s of CPU and the recorder about 0.3 s.
    Six policy processes stopped at once on two shared cores took 4-5 s for it, past the
    mission runner's 5 s grace; ending here takes them a few hundredths of a second.
    """
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # closed by the reader, or by us
            stream.flush()
    ctypes.CDLL(None).fflush(None)  # rcutils' console output goes through C stdio
    os._exit(code)


def run_node(make_nodes, args=None):
    """Entry point of a node executable: :func:`spin_nodes`, then :func:`end_process`."""
    end_process(spin_nodes(make_nodes, args))
