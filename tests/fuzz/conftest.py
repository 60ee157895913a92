"""Property-based fuzzing of the formation core and of the nodes' handlers (hypothesis).

Profiles (``USV_FUZZ_PROFILE``):

- ``ci`` (the default): 60 examples per property, derandomized (the examples follow from the
  test's source, so a fresh clone runs exactly what CI ran) and no example database;
- ``bench`` (``benchmarks/fuzz.py``): ``USV_FUZZ_EXAMPLES`` examples per property (default
  600), random, with the example database under ``output/hypothesis`` so that a failure it
  finds is replayed first on the next run.

The node tests build the simulator, the manager and policy nodes in this process, on one
rclpy context per module (on the run's leased ROS domain), and call their callbacks directly:
no executor, no discovery, no other process. A node takes about 0.4 s to build, so each test
builds its nodes once and every example starts from the state the test resets.

With ``USV_FUZZ_REPORT=FILE`` every property appends one JSON line to FILE: its test id, the
cases hypothesis ran (all phases), how many passed and failed, and the wall time.
"""

import contextlib
import json
import os
from pathlib import Path
import sys
import time

from hypothesis import HealthCheck
from hypothesis import settings
from hypothesis.database import DirectoryBasedExampleDatabase
import pytest

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent.parent
sys.path.insert(0, str(HERE))
try:
    import usv_formation  # noqa: F401
except ImportError:  # a bare checkout: the core is plain Python
    sys.path.insert(0, str(REPO_ROOT / 'ros_ws' / 'src' / 'usv_formation'))

# Node callbacks take milliseconds and the machine is shared: no per-example deadline.
_COMMON = {'deadline': None,
           'suppress_health_check': [HealthCheck.too_slow, HealthCheck.data_too_large]}
settings.register_profile('ci', max_examples=60, derandomize=True, database=None, **_COMMON)
settings.register_profile(
    'bench', max_examples=int(os.environ.get('USV_FUZZ_EXAMPLES', '600')),
    database=DirectoryBasedExampleDatabase(str(REPO_ROOT / 'output' / 'hypothesis')),
    **_COMMON)
settings.load_profile(os.environ.get('USV_FUZZ_PROFILE', 'ci'))


@pytest.fixture(scope='module')
def make_node(module_ros_context):
    """Return ``make(node_class, **parameters)``: a quiet node, destroyed after the module."""
    from rclpy.logging import LoggingSeverity
    from rclpy.parameter import Parameter

    nodes = []

    def make(node_class, namespace=None, **parameters):
        overrides = [Parameter(name, value=value) for name, value in parameters.items()]
        kwargs = {'namespace': namespace} if namespace else {}
        node = node_class(context=module_ros_context, parameter_overrides=overrides, **kwargs)
        # Thousands of refusals are logged as warnings; errors still show.
        node.get_logger().set_level(LoggingSeverity.ERROR)
        nodes.append(node)
        return node

    yield make
    for node in reversed(nodes):
        node.destroy_node()


@pytest.hookimpl(hookwrapper=True, trylast=True)
def pytest_runtest_call(item):
    """With USV_FUZZ_REPORT, record the cases hypothesis ran for this test."""
    report = os.environ.get('USV_FUZZ_REPORT')
    if not report or not hasattr(item.obj, 'hypothesis'):
        yield
        return
    from hypothesis.statistics import collector

    stats = {}
    started = time.monotonic()
    with collector.with_value(stats.update):
        outcome = yield
    cases = [case for key, phase in stats.items() if key.endswith('-phase')
             for case in phase.get('test-cases', [])]
    record = {'test': item.nodeid, 'cases': len(cases),
              'passing': sum(case['status'] == 'valid' for case in cases),
              'failing': sum(case['status'] == 'interesting' for case in cases),
              'passed': outcome.excinfo is None,
              'wall_s': round(time.monotonic() - started, 2)}
    with contextlib.suppress(OSError), open(report, 'a', encoding='utf-8') as stream:
        stream.write(json.dumps(record) + '\n')
