"""
Test helper: one DDS participant (an rclpy Context with one node) per name in MINE.

Usage: python participants.py MINE OTHERS

MINE and OTHERS are comma-separated node names: this process's and those of the other
processes. The participants are created in the order of MINE, each with usv_graph's Fast DDS
profile (usv_graph.node_runner.init_ros), as every node of the graph is. Graph introspection
needs no spinning (rmw keeps the graph), so every 0.2 s each participant's node lists the
node names it discovered. Prints 'P sees all N' when participant P has discovered every name
of OTHERS, then 'every participant sees all N' once all of MINE have, and stays up until
SIGINT or SIGTERM; on the way out it prints, per participant that has not discovered every
name, the names it lacks.

Only the other processes' participants are awaited: the graph runs one participant per
process. (Participants of one process were seen to miss each other now and then with
explicit initial peers, which the graph never needs.)
"""

import signal
import sys
import time

import rclpy
from rclpy.context import Context
from rclpy.signals import SignalHandlerOptions
from usv_graph.node_runner import end_process
from usv_graph.node_runner import init_ros


def main():
    mine, every = sys.argv[1].split(','), set(sys.argv[2].split(','))
    stop = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda received, _frame: stop.append(received))
    nodes = {}
    for name in mine:
        context = Context()
        init_ros([], context=context, signal_handler_options=SignalHandlerOptions.NO)
        nodes[name] = rclpy.create_node(name, context=context)
    waiting = dict(nodes)
    while not stop:
        for name, node in list(waiting.items()):
            if every <= set(node.get_node_names()):
                print(f'{name} sees all {len(every)}', flush=True)
                del waiting[name]
                if not waiting:
                    print(f'every participant sees all {len(every)}', flush=True)
        time.sleep(0.2)
    for name, node in waiting.items():
        print(f'{name} lacks {sorted(every - set(node.get_node_names()))}', flush=True)
    for node in nodes.values():
        context = node.context
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    end_process(0)


if __name__ == '__main__':
    main()
