"""
Fixtures shared by every test of the repository.

ROS isolation
    Every test marked ``@pytest.mark.ros`` (or using the ``ros_domain`` fixture, which adds the
    mark) runs with its own ROS_DOMAIN_ID, leased from 1..100 with an fcntl lock on
    /tmp/usv-ros-domains/<id>.lock, and with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, so two
    test runs on one machine (two checkouts, CI and a developer) never see each other's
    nodes. The whole test run also holds a domain of its own, so a ROS test that forgets the
    mark still stays away from other runs. A lock dies with its process: no stale leases.

Processes
    ``processes.start([...])`` starts a subprocess with start_new_session (its own process
    group) and the current environment (the test's domain included). ``wait_for_line`` waits for
    a line of its output. At teardown every group gets SIGINT, then SIGKILL after a grace
    period, so nothing is left running, even when the test failed.

In-test rclpy
    ``ros_context`` is an rclpy Context initialised on the test's domain and always shut
    down; ``ros_harness`` adds nodes, an executor and ``spin_until``.

Mark ROS tests with ``@pytest.mark.ros``; ``pytest -m 'not ros'`` runs the rest.
"""

import contextlib
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
try:
    from usv_tools.domain_lease import lease_domain
except ImportError:  # the workspace overlay is not sourced; the module is plain Python
    sys.path.insert(0, str(REPO_ROOT / 'ros_ws' / 'src' / 'usv_tools'))
    from usv_tools.domain_lease import lease_domain


def ros_test_environment(domain_id):
    """Return the environment variables that put a process on domain_id, localhost only."""
    return {
        'ROS_DOMAIN_ID': str(domain_id),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'PYTHONUNBUFFERED': '1',
        'RCUTILS_LOGGING_BUFFERED_STREAM': '0',
        'RCUTILS_COLORIZED_OUTPUT': '0',
    }


def pytest_collection_modifyitems(items):
    for item in items:
        if 'ros_domain' in getattr(item, 'fixturenames', ()):
            item.add_marker(pytest.mark.ros)


@pytest.fixture(scope='session', autouse=True)
def _session_ros_domain():
    """Hold one domain for the whole test run and make it the default of every test."""
    lease = lease_domain(' '.join(sys.argv))
    saved = {key: os.environ.get(key) for key in ros_test_environment(0)}
    os.environ.update(ros_test_environment(lease.domain_id))
    os.environ.pop('ROS_LOCALHOST_ONLY', None)  # deprecated; would conflict with the range
    try:
        yield lease.domain_id
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        lease.release()


@pytest.fixture
def ros_domain(monkeypatch):
    """Lease a ROS_DOMAIN_ID for this test and put it (and LOCALHOST discovery) in os.environ."""
    lease = lease_domain(' '.join(sys.argv))
    for key, value in ros_test_environment(lease.domain_id).items():
        monkeypatch.setenv(key, value)
    try:
        yield lease.domain_id
    finally:
        lease.release()


@pytest.fixture(autouse=True)
def _ros_marker_gets_domain(request):
    if request.node.get_closest_marker('ros') is not None:
        request.getfixturevalue('ros_domain')


class ManagedProcess:
    """A subprocess in its own process group whose stdout and stderr lines are collected."""

    def __init__(self, args, env, cwd):
        self.args = [str(a) for a in args]
        self.popen = subprocess.Popen(
            self.args, env=env, cwd=cwd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, start_new_session=True, text=True, errors='replace')
        self.pgid = self.popen.pid  # start_new_session: the child leads a new group
        self.lines = {'stdout': [], 'stderr': []}
        self._changed = threading.Condition()
        self._readers = [
            threading.Thread(target=self._read, args=(stream, name), daemon=True)
            for stream, name in ((self.popen.stdout, 'stdout'), (self.popen.stderr, 'stderr'))]
        for reader in self._readers:
            reader.start()

    def _read(self, stream, name):
        for line in stream:
            with self._changed:
                self.lines[name].append(line.rstrip('\n'))
                self._changed.notify_all()
        stream.close()
        with self._changed:
            self._changed.notify_all()

    @property
    def stdout(self):
        return '\n'.join(self.lines['stdout'])

    @property
    def stderr(self):
        return '\n'.join(self.lines['stderr'])

    @property
    def returncode(self):
        return self.popen.poll()

    def describe(self):
        """Return the command, exit code and output, for assertion messages."""
        return (f'command: {" ".join(self.args)}\nexit code: {self.popen.poll()}\n'
                f'--- stdout ---\n{self.stdout}\n--- stderr ---\n{self.stderr}')

    def wait_for_line(self, pattern, stream='any', timeout=60.0):
        """
        Return the first line of stream ('stdout', 'stderr' or 'any') matching regex pattern.

        Raises AssertionError (with the output so far) when the process ends or timeout
        seconds pass first; the timeout is a safety net, not a measurement.
        """
        regex = re.compile(pattern)
        names = ('stdout', 'stderr') if stream == 'any' else (stream,)
        deadline = time.monotonic() + timeout
        with self._changed:
            while True:
                for name in names:
                    for line in self.lines[name]:
                        if regex.search(line):
                            return line
                finished = self.popen.poll() is not None and not any(
                    r.is_alive() for r in self._readers)
                remaining = deadline - time.monotonic()
                if finished or remaining <= 0:
                    why = 'exited' if finished else f'gave no such line within {timeout} s'
                    raise AssertionError(f'process {why} before printing a line matching '
                                         f'{pattern!r}\n{self.describe()}')
                self._changed.wait(min(remaining, 0.5))

    def wait(self, timeout=60.0):
        """Wait for the process to exit (and its output to be read); return the exit code."""
        try:
            code = self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            # PYTHONFAULTHANDLER (set by ProcessGroup.start) makes SIGABRT print every
            # thread's Python stack: where the process hangs goes into the message.
            self._signal_group(signal.SIGABRT)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.popen.wait(10.0)
            for reader in self._readers:
                reader.join(10.0)
            raise AssertionError(f'process still running after {timeout} s (then SIGABRT)\n'
                                 f'{self.describe()}') from None
        for reader in self._readers:
            reader.join(timeout)
        return code

    def _signal_group(self, signum):
        try:
            os.killpg(self.pgid, signum)
            return True
        except (ProcessLookupError, PermissionError):
            return False

    def stop(self, grace=5.0):
        """SIGINT the whole group, wait up to grace seconds, then SIGKILL what is left."""
        if self.popen.poll() is None:
            self._signal_group(signal.SIGINT)
            try:
                self.popen.wait(grace)
            except subprocess.TimeoutExpired:
                pass
        self._signal_group(signal.SIGKILL)  # also children that outlived the leader
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.popen.wait(grace)
        for reader in self._readers:
            reader.join(grace)


class ProcessGroup:
    """Starts ManagedProcess objects and stops every one of them at teardown."""

    def __init__(self):
        self.started = []

    def start(self, args, env=None, cwd=None, extra_env=None):
        """Start args (a list) with os.environ (or env) plus extra_env; return the process."""
        full_env = dict(os.environ if env is None else env)
        full_env.setdefault('PYTHONFAULTHANDLER', '1')
        full_env.update(extra_env or {})
        process = ManagedProcess(args, full_env, cwd or REPO_ROOT)
        self.started.append(process)
        return process

    def stop_all(self):
        for process in reversed(self.started):
            process.stop()


@pytest.fixture
def processes():
    """Start subprocesses that are all stopped (SIGINT, then SIGKILL) at teardown."""
    group = ProcessGroup()
    try:
        yield group
    finally:
        group.stop_all()


@contextlib.contextmanager
def rclpy_context(domain_id):
    """Yield an rclpy Context initialised on domain_id; always shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(args=[], context=context, domain_id=domain_id)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture(scope='module')
def module_ros_context(_session_ros_domain):
    """Yield an rclpy Context on the run's ROS domain, shared by one test module's nodes."""
    with rclpy_context(_session_ros_domain) as context:
        yield context


@pytest.fixture
def ros_context(ros_domain):
    """Yield an rclpy Context on the test's ROS domain."""
    with rclpy_context(ros_domain) as context:
        yield context


class RosHarness:
    """Nodes and an executor on one rclpy Context, for tests."""

    def __init__(self, context):
        from rclpy.executors import SingleThreadedExecutor

        self.context = context
        self.executor = SingleThreadedExecutor(context=context)
        self.nodes = []

    def node(self, name, **kwargs):
        """Create a node on the context and add it to the executor."""
        import rclpy

        node = rclpy.create_node(name, context=self.context, **kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, predicate, timeout=60.0, period=0.05):
        """Spin until predicate() is true; AssertionError after timeout s (safety net)."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f'condition not met within {timeout} s')
            self.executor.spin_once(timeout_sec=period)

    def close(self):
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()


@pytest.fixture
def ros_harness(ros_context):
    """Yield a RosHarness on the test's domain; nodes and context are cleaned up after."""
    harness = RosHarness(ros_context)
    try:
        yield harness
    finally:
        harness.close()
