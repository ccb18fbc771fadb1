"""catenary_node: the catenary stiffness k_c (Eq. 23) for the current time and position.

Subscribes ``/clock`` (sim time, published by sim_node every step) and answers each tick with
``/panto/catenary/stiffness`` stamped with that time: name ['k_c', 'x_track'], position
[k_c N/m, track position m], with x_track = x0 + v t (x0 the start of the scenario's first span).
Parameters: ``scenario``, ``speed_kmh`` (negative: the scenario's), ``params_file``.
"""
from __future__ import annotations

import sys
from typing import Any, Sequence

from panto_ros.middleware import create_node, run_main, stamp_to_ns, topics
from panto_ros.middleware.cdr import JointStateEncoder
from panto_ros.nodes.common import MODEL_PARAMETERS, model_params, speed_or_none
from panto_ros.sim.realtime import freeze_startup_objects
from panto_ros.sim.scenarios import build

PARAMETERS = {
    'params_file': MODEL_PARAMETERS['params_file'],
    'case': MODEL_PARAMETERS['case'],
    'scenario': MODEL_PARAMETERS['scenario'],
    'speed_kmh': MODEL_PARAMETERS['speed_kmh'],
    'pantograph_model': MODEL_PARAMETERS['pantograph_model'],
}


def body(args: Sequence[str] | None) -> int:
    node = create_node('catenary_node', args=args, parameters=PARAMETERS)
    try:
        setup = build(node.get_parameter('scenario'), model_params(node), speed_kmh=speed_or_none(node))
        cat = setup.catenary
        pub = node.create_publisher(topics.CATENARY_STIFFNESS.type, topics.CATENARY_STIFFNESS.name,
                                    qos=topics.CATENARY_STIFFNESS.qos)

        enc = JointStateEncoder(['k_c', 'x_track'], 2)      # one struct.pack per /clock (1 kHz)

        def on_clock(msg: Any) -> None:
            t_ns = stamp_to_ns(msg.clock)
            t = t_ns * 1e-9
            pub.publish_cdr(enc.encode(t_ns, (cat.k_c(t), cat.x0 + cat.v * t)))

        node.create_subscription(topics.CLOCK.type, topics.CLOCK.name, on_clock, qos=topics.CLOCK.qos)
        node.logger.info(f'catenary_node ready: v = {cat.v * 3.6:.1f} km/h, L_c = {cat.p.L_c} m')
        freeze_startup_objects()
        node.spin()
    finally:
        node.shutdown()
    return 0


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``catenary_node``."""
    return run_main(body, args, name='catenary_node')


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
