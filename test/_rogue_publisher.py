"""A rogue publisher of the damper kinematics, as its own process (test_ros2_security.py).

    python3 test/_rogue_publisher.py SECONDS X [PROGRESS_FILE] [--ros-args --enclave NAME]

Publishes x = X [m] at ~200 Hz for SECONDS through panto_ros's middleware (``PANTO_BACKEND``:
rclpy or dds), in the domain and
security environment it was given (it imports no test helper, which would pick a domain of its
own), and prints ``ROGUE sent N matched M`` -- or ``ROGUE WRITER REFUSED: ...`` and exits 4
when its own middleware refuses the writer. With PROGRESS_FILE (sim_node's ``progress_file``,
``t duration state``, rewritten at 2 Hz and at once when the run ends) it creates its writer only
once that run is RUNNING past t = 0 (its participant joins at start) and appends ``during_run D sim_t T0 T1``: D of the N
samples were sent while the file said RUNNING, T0/T1 the sim time [s] it read when it started
and stopped publishing (exit 5 if the run did not start within 120 s).
"""
from __future__ import annotations

import os
import sys
import time


def main(argv: list[str]) -> int:
    seconds, x = float(argv[0]), float(argv[1])
    progress = argv.pop(2) if len(argv) > 2 and not argv[2].startswith('-') else ''
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
    from panto_ros.middleware import create_node, topics
    from panto_ros.nodes.common import joint_state
    # the participant joins at once (its discovery and, secured, its handshakes take ~0.5-1 s);
    # the writer only once the run is RUNNING, so that it is never the bridge's first writer.
    # (Joining late too, a rogue began publishing when a quiet host's 1 s lockstep run was
    # nearly over: 24 samples during it.)
    node = create_node('rogue', args=argv[2:], install_signal_handlers=False)
    if progress:
        deadline = time.monotonic() + 120.0
        while _sim_t(progress) <= 0.0:
            if time.monotonic() > deadline:
                print('ROGUE: the run did not start', flush=True)
                node.shutdown()
                return 5
            time.sleep(0.005)
        sim_t0 = _sim_t(progress)
    try:
        pub = node.create_publisher(topics.DAMPER_KINEMATICS.type, topics.DAMPER_KINEMATICS.name,
                                    qos=topics.DAMPER_KINEMATICS.qos)
    except Exception as err:              # noqa: BLE001 - reported to the test
        print(f'ROGUE WRITER REFUSED: {err}', flush=True)
        node.shutdown()
        return 4
    cls = node.msg_type(topics.DAMPER_KINEMATICS.type)
    sent, matched, during = 0, 0, 0
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        pub.publish(joint_state(cls, time.time_ns(), ['s', 'x'], [1.0, x], [0.0, 0.0]))
        sent += 1
        during += bool(progress) and _sim_t(progress) > 0.0
        matched = max(matched, pub.matched_count())
        time.sleep(0.005)
    sim_t = (f' during_run {during} sim_t {sim_t0:.3f} {_sim_t(progress, running=False):.3f}'
             if progress else '')
    print(f'ROGUE sent {sent} matched {matched}{sim_t}', flush=True)
    node.shutdown()
    return 0


def _sim_t(path: str, running: bool = True) -> float:
    """The run's sim time in ``path`` [s]; -1 before it exists, for a torn line or (``running``)
    when the run is not RUNNING."""
    try:
        with open(path, encoding='utf-8') as fh:
            t, _duration, state = fh.read().split()[:3]
        return float(t) if state == 'RUNNING' or not running else -1.0
    except (OSError, ValueError):
        return -1.0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
