"""The simulator's spawn and remove services as the formation manager calls them."""

import threading

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.executors import SingleThreadedExecutor
from usv_formation_msgs.srv import RemoveVessel
from usv_formation_msgs.srv import SpawnVessel
from usv_graph.topics import REMOVE_SERVICE
from usv_graph.topics import SPAWN_SERVICE


class SimulatorClient:
    """The simulator's spawn and remove services, callable from inside the manager's callbacks.

    The clients live on a node of their own (same process and context, so no further DDS
    participant) spun by a SingleThreadedExecutor on a background thread: a manager callback
    can then wait for the simulator's answer while the thread delivers it. That keeps join
    and leave plain functions, which the EventsExecutor the manager runs on requires (it
    cannot run coroutine callbacks), and the manager's own callbacks on one thread.
    """

    def __init__(self, timeout, context=None):
        self.timeout = timeout  # callable: the manager's current parameter value
        self._context = context  # the manager's; None: rclpy's default context
        self.node = rclpy.create_node('formation_manager_simulator_client', context=context)
        self.spawn = self.node.create_client(SpawnVessel, SPAWN_SERVICE)
        self.remove = self.node.create_client(RemoveVessel, REMOVE_SERVICE)
        self._executor = SingleThreadedExecutor(context=context)
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='simulator_client', daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            while rclpy.ok(context=self._context) and not self._stop.is_set():
                self._executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:
            pass

    def call(self, client, request):
        """Return the response of ``client`` to ``request``, or None after the timeout."""
        return client.call(request, timeout_sec=self.timeout())

    def destroy(self):
        """Stop the thread and destroy the node."""
        # The context is still up (signals only end the main spin): the thread must leave
        # its spin before the executor and the node go.
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
