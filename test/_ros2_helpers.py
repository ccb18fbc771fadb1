"""Helpers of the tests that run against a REAL ROS 2 Jazzy (test/test_ros2_*.py).

They run where a ROS 2 environment is sourced -- ``rclpy`` importable by the interpreter that runs
pytest and ``ros2`` on PATH -- and skip with that reason elsewhere (the venv of the README's test
command has neither). ``.ci/run`` sources ``../shared/ros2/ensure.sh``'s environment and runs them
with Debian's ``/usr/bin/python3``.

The package is built once per test session with ``colcon build`` into a scratch workspace (from
this checkout, so ``ros2 run``/``ros2 launch`` run the code under test) and that workspace's
``local_setup.bash`` is sourced into the children's environment. Every child gets the loopback-only
DDS configuration and this test process's own ``ROS_DOMAIN_ID`` (:mod:`_dds_helpers`), and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; children are started in their own session (setsid)
with SIGINT at its default, as from a terminal, so that a signal reaches what the test means.
"""
from __future__ import annotations

import importlib.util
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from _dds_helpers import DOMAIN_ID, REPO, child_env, require_loopback

require_loopback()
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


def ros2_skip_reason() -> str | None:
    """Why the real-ROS tests cannot run here, or None."""
    if importlib.util.find_spec('rclpy') is None:
        return f'no ROS 2 sourced: rclpy is not importable by {sys.executable}'
    if shutil.which('ros2') is None:
        return 'no ROS 2 sourced: ros2 is not on PATH'
    if shutil.which('colcon') is None:
        return 'no colcon on PATH (needed to build panto_ros into a scratch workspace)'
    return None


SKIP_REASON = ros2_skip_reason()
#: ``pytestmark`` of every test_ros2_*.py module.
needs_ros2 = pytest.mark.skipif(SKIP_REASON is not None, reason=SKIP_REASON or '')

_WORKSPACE: dict[str, object] = {}


def workspace_env() -> dict[str, str]:
    """The environment of a sourced scratch workspace with panto_ros built from this checkout
    (built once per session, ~5 s; ``PANTO_ROS2_WS``: use that install instead)."""
    if 'env' in _WORKSPACE:
        return dict(_WORKSPACE['env'])  # type: ignore[arg-type]
    given = os.environ.get('PANTO_ROS2_WS', '')     # .ci/run: the install it built
    if given:
        install = Path(given)
    else:
        ws = Path(tempfile.mkdtemp(prefix='panto_ros2_ws_'))
        build = subprocess.run(
            ['colcon', 'build', '--packages-select', 'panto_ros', '--base-paths', str(REPO),
             '--build-base', str(ws / 'build'), '--install-base', str(ws / 'install')],
            cwd=ws, capture_output=True, text=True, timeout=300)
        assert build.returncode == 0, f'colcon build failed:\n{build.stdout}\n{build.stderr}'
        install = ws / 'install'
    dump = subprocess.run(['bash', '-c', f'. "{install}/local_setup.bash" >/dev/null && env -0'],
                          capture_output=True, timeout=60, env=dict(os.environ))
    assert dump.returncode == 0, dump.stderr
    env = dict(item.split('=', 1) for item in dump.stdout.decode().split('\0') if '=' in item)
    _WORKSPACE.update(env=env, install=install)
    return dict(env)


def share_dir() -> Path:
    """``share/panto_ros`` of the scratch workspace (installed config/ and launch/)."""
    workspace_env()
    return Path(str(_WORKSPACE['install'])) / 'panto_ros' / 'share' / 'panto_ros'


def ros_env(backend: str = 'rclpy', **extra: str) -> dict[str, str]:
    """Child environment: the sourced workspace, loopback DDS, our domain, the given backend."""
    env = child_env()
    env.update({k: v for k, v in workspace_env().items()
                if k in ('AMENT_PREFIX_PATH', 'PYTHONPATH', 'PATH', 'COLCON_PREFIX_PATH',
                         'LD_LIBRARY_PATH', 'CMAKE_PREFIX_PATH')})
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    env.update(PANTO_BACKEND=backend, ROS_DOMAIN_ID=str(DOMAIN_ID),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', RCUTILS_COLORIZED_OUTPUT='0',
               RCUTILS_LOGGING_BUFFERED_STREAM='0')
    env.update(extra)
    return env


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


#: Every :class:`Proc` not yet killed (:func:`kill_leftovers` ends them after each test).
_LIVE: list['Proc'] = []


class Proc:
    """A child in its own session and process group, output to a file (read with :meth:`output`).

    Everything the child starts (``ros2 launch``'s nodes, ``ros2 run``'s node) stays in that
    group, so :meth:`kill` ends them all even when the direct child has already exited; the
    :func:`no_leaked_processes` fixture calls it for every Proc of a test."""

    def __init__(self, argv: list[str], env: dict[str, str], log_dir: Path, name: str) -> None:
        self.name = name
        self.log = log_dir / f'{name}.log'
        self._fh = open(self.log, 'w', encoding='utf-8')
        self.popen = subprocess.Popen(argv, env=env, stdout=self._fh, stderr=subprocess.STDOUT,
                                      cwd=str(log_dir), start_new_session=True,
                                      preexec_fn=_default_sigint)
        self.pgid = self.popen.pid          # start_new_session: the child leads its group
        _LIVE.append(self)

    def output(self) -> str:
        if not self._fh.closed:
            self._fh.flush()
        return self.log.read_text(encoding='utf-8', errors='replace')

    def wait_for_output(self, pattern: str, timeout_s: float) -> re.Match | None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            found = re.search(pattern, self.output())
            if found or self.popen.poll() is not None:
                return found or re.search(pattern, self.output())
            time.sleep(0.1)
        return None

    def signal(self, signum: int) -> None:
        """Send ``signum`` to the child's process group (as a terminal's Ctrl-C does)."""
        if self.popen.poll() is None:
            os.killpg(self.pgid, signum)

    def child_pids(self) -> list[int]:
        """The direct children of the child (``ros2 run``'s node process), from /proc."""
        kids = []
        for entry in os.listdir('/proc'):
            if entry.isdigit():
                try:
                    with open(f'/proc/{entry}/stat', encoding='ascii', errors='replace') as fh:
                        ppid = int(fh.read().rsplit(')', 1)[1].split()[1])
                except (OSError, ValueError, IndexError):
                    continue
                if ppid == self.popen.pid:
                    kids.append(int(entry))
        return kids

    def signal_node(self, signum: int) -> None:
        """Send ``signum`` to the node that ``ros2 run`` started (its only child), as ``kill``
        or a service manager would; ``ros2 run`` then returns the node's exit code. (A SIGTERM
        to ``ros2 run`` itself kills it at once and leaves the node running: ros2cli#895.)"""
        (pid,) = self.child_pids()
        os.kill(pid, signum)

    def wait(self, timeout_s: float) -> int:
        try:
            return self.popen.wait(timeout_s)
        finally:
            if not self._fh.closed:
                self._fh.flush()

    def group_alive(self) -> bool:
        """Whether any process of the child's group still exists."""
        try:
            os.killpg(self.pgid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True

    def kill(self) -> None:
        """SIGKILL the whole process group (also after the direct child exited) and reap."""
        try:
            os.killpg(self.pgid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        try:
            self.popen.wait(10)
        except subprocess.TimeoutExpired:
            pass
        deadline = time.monotonic() + 10
        while self.group_alive() and time.monotonic() < deadline:   # grandchildren (re-parented)
            time.sleep(0.05)
        if not self._fh.closed:
            self._fh.close()
        if self in _LIVE:
            _LIVE.remove(self)


def kill_leftovers() -> list[str]:
    """Kill every :class:`Proc` still registered; return the names of those whose group was
    still alive (a test that leaves a process running is a leak)."""
    leaked = []
    for proc in list(_LIVE):
        if proc.group_alive():
            leaked.append(proc.name)
        proc.kill()
    return leaked


@pytest.fixture(autouse=True)
def no_leaked_processes():
    """Finalizer of every real-ROS test: no child process group survives the test."""
    yield
    kill_leftovers()


def assert_clean(text: str, what: str) -> None:
    """No traceback and nothing at ERROR or FATAL in a process's output."""
    assert 'Traceback' not in text, f'{what} printed a traceback:\n{text}'
    bad = [line for line in text.splitlines() if re.search(r'\[(ERROR|FATAL)\]', line)]
    assert not bad, f'{what} logged at ERROR:\n' + '\n'.join(bad) + f'\n--- full output:\n{text}'


def ros2_run(node: str, *ros_args: str) -> list[str]:
    """``ros2 run panto_ros NODE --ros-args ...``."""
    return ['ros2', 'run', 'panto_ros', node, '--ros-args', *ros_args]


def python_node(node: str, *ros_args: str) -> list[str]:
    """The same node as ``python3 -m`` (for a DDS-backend node in a mixed graph)."""
    return [sys.executable, '-m', f'panto_ros.nodes.{node}', '--ros-args', *ros_args]


def sim_node_topics() -> dict[str, str]:
    """Every topic sim_node publishes, ``{name: type}``: with ``wait_for_subscribers`` = 1 it
    starts only once a reader (the recorder, or a :class:`Collector`) matched each of them."""
    from panto_ros.middleware import topics as t
    return {s.name: s.type for s in (t.DAMPER_KINEMATICS, t.FRAMEWORK_STATE, t.HEAD_STATE,
                                     t.CONTACT_FORCE, t.SIM_STATUS, t.SIM_TIMING, t.CLOCK)}


class Collector:
    """A plain rclpy node in the test process (an independent peer, not the backend under test)
    that keeps every message of some topics: ``{topic: [(stamp_ns, msg), ...]}``."""

    def __init__(self, topics: dict[str, str], depth: int = 10_000) -> None:
        import threading

        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions

        self.got: dict[str, list] = {topic: [] for topic in topics}
        self._context = Context()
        rclpy.init(context=self._context, domain_id=DOMAIN_ID,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('panto_test_collector', context=self._context)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                         reliability=ReliabilityPolicy.RELIABLE)
        for topic, ros_type in topics.items():
            pkg, _, name = ros_type.split('/')
            cls = getattr(importlib.import_module(f'{pkg}.msg'), name)
            self.node.create_subscription(cls, topic, self._keep(topic), qos)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _keep(self, topic: str):
        def keep(msg) -> None:
            stamp = getattr(msg, 'header', None)
            stamp = msg.clock if stamp is None else stamp.stamp
            self.got[topic].append((stamp.sec * 1_000_000_000 + stamp.nanosec, msg))
        return keep

    def _spin(self) -> None:
        while not self._stop.is_set():
            self._executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self._executor.shutdown(1.0)
        self.node.destroy_node()
        self._context.try_shutdown()
