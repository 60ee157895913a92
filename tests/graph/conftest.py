"""Fixtures of the node-graph tests: a Graph launcher and a Watcher on the test's domain."""

from graph_harness import Graph
from graph_harness import Watcher
import pytest


@pytest.fixture
def launch(processes, ros_harness):
    """Return a starter of simulator and manager (after the test's node): a Graph."""
    def start(name, goal, **options):
        return Graph(processes, name, goal, **options)
    return start


@pytest.fixture
def watch(ros_harness):
    """Return a maker of Watcher objects (create one before the graph steps)."""
    return lambda ids: Watcher(ros_harness, ids)
