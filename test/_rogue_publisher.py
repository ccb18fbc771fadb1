"""A rogue publisher of the damper kinematics, as its own process (test_ros2_security.py).

    python3 test/_rogue_publisher.py SECONDS X [--ros-args --enclave NAME]

Publishes x = X [m] at ~200 Hz for SECONDS through panto_ros's middleware (``PANTO_BACKEND``:
rclpy or dds), in the domain and
security environment it was given (it imports no test helper, which would pick a domain of its
own), and prints ``ROGUE sent N matched M`` -- or ``ROGUE WRITER REFUSED: ...`` and exits 4
when its own middleware refuses the writer.
"""
from __future__ import annotations

import os
import sys
import time


def main(argv: list[str]) -> int:
    seconds, x = float(argv[0]), float(argv[1])
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
    from panto_ros.middleware import create_node, topics
    from panto_ros.nodes.common import joint_state
    node = create_node('rogue', args=argv[2:], install_signal_handlers=False)
    try:
        pub = node.create_publisher(topics.DAMPER_KINEMATICS.type, topics.DAMPER_KINEMATICS.name,
                                    qos=topics.DAMPER_KINEMATICS.qos)
    except Exception as err:              # noqa: BLE001 - reported to the test
        print(f'ROGUE WRITER REFUSED: {err}', flush=True)
        node.shutdown()
        return 4
    cls = node.msg_type(topics.DAMPER_KINEMATICS.type)
    sent, matched = 0, 0
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        pub.publish(joint_state(cls, time.time_ns(), ['s', 'x'], [1.0, x], [0.0, 0.0]))
        sent += 1
        matched = max(matched, pub.matched_count())
        time.sleep(0.005)
    print(f'ROGUE sent {sent} matched {matched}', flush=True)
    node.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
