"""Deterministic hardware-in-the-loop run: coupled stepper <-> bridge <-> CAN <-> bench emulator.

The whole HIL path of the node graph -- the damper kinematics of the
:class:`~panto_ros.sim.stepper.CoupledStepper`, the :class:`~panto_ros.bench.bridge.BenchBridge`
(clamps, soft start, watchdogs, delay measurement, compensation), real CAN frames through the
DBC codec, and the :class:`~panto_ros.bench.emulator.BenchEmulator` (actuator with bandwidth and
transport delay, "true" damper, sensor noise and quantisation) -- stepped in lock-step on one
clock, so that a run is repeatable and needs no real-time host. The bench force measured in
cycle n is used for simulation step n (the newest force the bridge has), exactly as sim_node
uses the latest force in realtime mode.

Used by ``test_hil.py`` to compare a HIL run with the all-virtual run of the same damper model,
and to measure what the delay compensation gains.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from panto_ros.bench.bridge import BridgeState
from panto_ros.bench.testing import LockstepRig
from panto_ros.errors import BenchOperationError
from panto_ros.sim.scenarios import Setup
from panto_ros.sim.stepper import CoupledStepper


@dataclass
class HilRun:
    """Time series of a lock-step HIL run (lists, SI units) and the bridge's final status."""

    t: list[float]
    F_c: list[float]
    F_d: list[float]
    x_cmd: list[float]
    x_meas: list[float]
    status: dict[str, Any]


def run_hil_lockstep(setup: Setup, *, interface: str, channel: str,
                     bridge_params: Mapping[str, Any] | None = None,
                     emulator_params: Mapping[str, Any] | None = None,
                     max_ramp_cycles: int = 20000) -> HilRun:
    """Run ``setup`` with the damper force measured on the (emulated) bench.

    The bench starts at the simulation's initial stroke; the bridge's soft start is completed
    (simulation held at t = 0) before the first simulation step.

    Raises
    ------
    BenchOperationError
        If the bridge latches a fault (its detail is in the message).
    """
    stepper = CoupledStepper(setup.model, setup.y0, h=1e-3)
    _, _, x0, _ = stepper.damper_kinematics()
    emu_p = dict(emulator_params or {})
    emu_p.setdefault('actuator', {})
    emu_p['actuator'] = {**emu_p['actuator'], 'initial_stroke_m': x0}
    br_p = dict(bridge_params or {})
    n_steps = int(round(setup.duration / stepper.h))
    k_c = setup.catenary.k_c
    out = HilRun([], [], [], [], [], {})
    with LockstepRig(br_p, emu_p, interface=interface, channel=channel) as rig:
        bridge = rig.bridge
        rig.run(20, lambda t: (x0, 0.0))                # feedback and heartbeats first
        bridge.activate(rig.t)
        for _ in range(max_ramp_cycles):
            if bridge.state is BridgeState.ACTIVE:
                break
            rig.tick(x0, 0.0)
            if bridge.faults:
                raise BenchOperationError(f'bridge fault during the soft start: {bridge.status()["fault_detail"]}')
        else:
            raise BenchOperationError('soft start did not finish')
        for _ in range(n_steps):
            t = stepper.t
            _, _, x, x_dot = stepper.damper_kinematics()
            cmd = rig.tick(x, x_dot)
            f = bridge.force
            if bridge.faults or f is None or not f.valid:
                raise BenchOperationError(f'bridge fault at t = {t:.3f} s: {bridge.status()["fault_detail"]}')
            row = stepper.step(f.force_n, k_c(t))
            out.t.append(t)
            out.F_c.append(row[10])
            out.F_d.append(f.force_n)
            out.x_cmd.append(cmd.stroke_m if cmd is not None else math.nan)
            out.x_meas.append(f.stroke_m)
        out.status = bridge.status()
    return out
