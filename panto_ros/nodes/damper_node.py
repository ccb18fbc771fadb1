"""damper_node: a virtual damper on topics.

Subscribes ``/panto/damper/kinematics`` (s, x, x_dot at sim time t_n), publishes
``/panto/damper/force`` (F_d [N], tension positive) with the same stamp -- the same topic and
type as ``damper_bridge_node``, so sim_node cannot tell them apart.

Parameters: ``model`` (linear | simplified | full), ``damper_model`` (a model file written by
``panto diagnose``; overrides ``model``), ``case``, ``params_file``, ``temperature_c``.

A repeated stamp (sim_node re-sending a request in lockstep) is answered from a cache without
stepping a stateful model twice; a stamp earlier than the last one starts a new run (reset).
"""
from __future__ import annotations

import math
import sys
from typing import Any, Sequence

from panto_ros.errors import ParameterError
from panto_ros.middleware import create_node, run_main, topics
from panto_ros.model.damper import make_damper
from panto_ros.middleware.cdr import WrenchStampedEncoder
from panto_ros.nodes.common import MODEL_PARAMETERS, JointInput, model_params
from panto_ros.sim.realtime import freeze_startup_objects

PARAMETERS = {
    'params_file': MODEL_PARAMETERS['params_file'],
    'case': MODEL_PARAMETERS['case'],
    'pantograph_model': MODEL_PARAMETERS['pantograph_model'],
    'model': 'simplified',
    'damper_model': '',
    'temperature_c': 20.0,
}


class VirtualDamper:
    """The node's logic, free of the middleware: one force per kinematics sample."""

    def __init__(self, model: Any) -> None:
        self.model = model
        self.last_ns: int | None = None
        self.last_force = 0.0
        self.resets = 0

    def force(self, t_ns: int, x: float, x_dot: float, temperature_c: float) -> float:
        if not (math.isfinite(x) and math.isfinite(x_dot)):
            raise ValueError(f'non-finite damper kinematics at t = {t_ns} ns: x = {x}, x_dot = {x_dot}')
        if self.last_ns is not None:
            if t_ns == self.last_ns:
                return self.last_force
            if t_ns < self.last_ns:
                self.model.reset()
                self.resets += 1
        self.last_force = self.model.step(t_ns * 1e-9, x, x_dot, temperature_c)
        self.last_ns = t_ns
        return self.last_force


def body(args: Sequence[str] | None) -> int:
    node = create_node('damper_node', args=args, parameters=PARAMETERS)
    try:
        params = model_params(node)
        spec = node.get_parameter('damper_model') or node.get_parameter('model')
        try:
            model = make_damper(spec, params)
        except Exception as err:
            raise ParameterError('model' if not node.get_parameter('damper_model') else 'damper_model',
                                 spec, str(err)) from err
        logic = VirtualDamper(model)
        temperature = float(node.get_parameter('temperature_c'))
        pub = node.create_publisher(topics.DAMPER_FORCE.type, topics.DAMPER_FORCE.name,
                                    qos=topics.DAMPER_FORCE.qos)

        enc = WrenchStampedEncoder('damper')     # one struct.pack per answer (1 kHz)

        kinematics = JointInput(node.logger, 'damper kinematics', 'x', ('position', 'velocity'))

        def on_kinematics(data: bytes) -> None:
            # taken as bytes and read by JointInput's cdr.JointStateDecoder (5 us; rclpy's
            # message conversion cost 36 us of each 1 kHz round trip here)
            got = kinematics.read(data)
            if got is None:
                return
            t_ns, (x, x_dot) = got
            try:
                F = logic.force(t_ns, x, x_dot, temperature)
            except ValueError as err:
                node.logger.error(f'{err}: no force published')
                return
            pub.publish_cdr(enc.encode(t_ns, F))

        node.create_subscription(topics.DAMPER_KINEMATICS.type, topics.DAMPER_KINEMATICS.name,
                                 on_kinematics, qos=topics.DAMPER_KINEMATICS.qos, raw=True)
        node.logger.info(f'damper_node ready: {model.describe()}')
        freeze_startup_objects()
        node.spin()
    finally:
        node.shutdown()
    return 0


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``damper_node``."""
    return run_main(body, args, name='damper_node')


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
