"""Round-trip latency benchmark of the middleware: sim -> damper -> sim over loopback.

Two processes, the project's own topics and types: the *pinger* (playing sim_node) publishes
``/panto/damper/kinematics`` (sensor_msgs/JointState) and spins until the *echo* (playing
damper_node) answers on ``/panto/damper/force`` (geometry_msgs/WrenchStamped) with the same
stamp; the time between the publish and the callback is one round trip.  This is a benchmark,
not a test: the numbers depend on the machine and its load.

Usage
-----
``python -m panto_ros.middleware.latency [--count N] [--warmup N]``

It starts the echo as a child process (``--echo`` mode), measures, and writes one summary line
(``p50``, ``p90``, ``p99``, ``max`` in ms) to stderr.  Both processes use
:func:`panto_ros.middleware.create_node`, hence the selected backend and, for DDS, the
loopback-only configuration.
"""
from __future__ import annotations

import argparse
import logging
import os
import subprocess
import sys
import time
from collections.abc import Sequence

from panto_ros.errors import MiddlewareError
from panto_ros.middleware import topics
from panto_ros.middleware.base import create_node, run_main, set_stamp, stamp_to_ns

__all__ = ['measure_round_trips', 'summarize', 'main']

_LOG = logging.getLogger('panto_ros.console')


def _echo(args: Sequence[str]) -> None:
    """Child: answer every kinematics message with a force message carrying the same stamp."""
    node = create_node('latency_echo', args=list(args))
    try:
        Force = node.msg_type(topics.DAMPER_FORCE.type)
        pub = node.create_publisher(topics.DAMPER_FORCE.type, topics.DAMPER_FORCE.name,
                                    qos=topics.DAMPER_FORCE.qos)

        def on_kinematics(msg: object) -> None:
            out = Force()
            out.header.stamp.sec = msg.header.stamp.sec
            out.header.stamp.nanosec = msg.header.stamp.nanosec
            out.wrench.force.z = 100.0 * msg.velocity[0]
            pub.publish(out)

        node.create_subscription(topics.DAMPER_KINEMATICS.type, topics.DAMPER_KINEMATICS.name,
                                 on_kinematics, qos=topics.DAMPER_KINEMATICS.qos)
        node.logger.info('echo ready')
        node.spin()
    finally:
        node.shutdown()


def measure_round_trips(count: int = 2000, warmup: int = 200,
                        timeout_s: float = 10.0) -> list[float]:
    """Measure sim -> damper -> sim round trips against an echo child process.

    Parameters
    ----------
    count : int, optional
        Round trips to record.
    warmup : int, optional
        Round trips to discard first.
    timeout_s : float, optional
        Maximum time to wait for discovery, and for each reply.

    Returns
    -------
    list of float
        Round-trip times [s], in measurement order.

    Raises
    ------
    MiddlewareError
        The echo did not come up or stopped answering.
    """
    child = subprocess.Popen([sys.executable, '-m', 'panto_ros.middleware.latency', '--echo'],
                             env=dict(os.environ))
    node = create_node('latency_pinger', args=[])
    try:
        Kin = node.msg_type(topics.DAMPER_KINEMATICS.type)
        pub = node.create_publisher(topics.DAMPER_KINEMATICS.type, topics.DAMPER_KINEMATICS.name,
                                    qos=topics.DAMPER_KINEMATICS.qos)
        replies: dict[int, int] = {}

        def on_force(msg: object) -> None:
            replies[stamp_to_ns(msg.header.stamp)] = time.perf_counter_ns()

        sub = node.create_subscription(topics.DAMPER_FORCE.type, topics.DAMPER_FORCE.name,
                                       on_force, qos=topics.DAMPER_FORCE.qos)
        if not (node.wait_for(lambda: sub.matched_count() >= 1, timeout_s)
                and node.wait_for_subscribers(pub, 1, timeout_s=timeout_s)):
            raise MiddlewareError('latency echo did not match within the timeout')
        msg = Kin()
        msg.name = ['s', 'x']
        msg.position = [0.45, 0.0]
        msg.velocity = [0.1, 0.1]
        results: list[float] = []
        for i in range(warmup + count):
            stamp = i + 1
            set_stamp(msg.header.stamp, stamp)
            sent = time.perf_counter_ns()
            pub.publish(msg)
            if not node.wait_for(lambda: stamp in replies, timeout_s):
                raise MiddlewareError(f'no reply to round trip {i}')
            if i >= warmup:
                results.append((replies.pop(stamp) - sent) * 1e-9)
            else:
                replies.pop(stamp)
        return results
    finally:
        node.shutdown()
        child.terminate()
        try:
            child.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def summarize(samples: Sequence[float]) -> dict[str, float]:
    """Percentiles of round-trip times.

    Parameters
    ----------
    samples : sequence of float
        Round-trip times [s].

    Returns
    -------
    dict
        ``p50``, ``p90``, ``p99``, ``max``, ``mean`` [s] and ``n``.
    """
    ordered = sorted(samples)
    if not ordered:
        raise ValueError('no samples')

    def pct(q: float) -> float:
        return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]

    return {'n': float(len(ordered)), 'p50': pct(0.50), 'p90': pct(0.90), 'p99': pct(0.99),
            'max': ordered[-1], 'mean': sum(ordered) / len(ordered)}


def main(args: Sequence[str] | None = None) -> int:
    """Command-line entry point (see the module docstring)."""
    def body(argv: Sequence[str] | None) -> int:
        parser = argparse.ArgumentParser(prog='panto_ros.middleware.latency')
        parser.add_argument('--count', type=int, default=2000)
        parser.add_argument('--warmup', type=int, default=200)
        parser.add_argument('--echo', action='store_true', help=argparse.SUPPRESS)
        options, rest = parser.parse_known_args(argv)
        if options.echo:
            _echo(rest)
            return 0
        stats = summarize(measure_round_trips(options.count, options.warmup))
        _LOG.info(
            f"round trip sim->damper->sim over {int(stats['n'])} samples: "
            f"p50 {stats['p50'] * 1e3:.3f} ms, p90 {stats['p90'] * 1e3:.3f} ms, "
            f"p99 {stats['p99'] * 1e3:.3f} ms, max {stats['max'] * 1e3:.3f} ms, "
            f"mean {stats['mean'] * 1e3:.3f} ms")
        return 0

    from panto_ros.middleware.base import _console_logger
    _console_logger()
    return run_main(body, args, name='latency')


if __name__ == '__main__':
    sys.exit(main())
