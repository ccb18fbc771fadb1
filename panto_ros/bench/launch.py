"""The bench's part of the HIL node graph (used by ``panto launch hil``, :mod:`panto_ros.launcher`).

Two cases:

* **a real bench** (``--bench-interface socketcan --bench-channel can0``): one process,
  ``damper_bridge_node``, on that bus;
* **no bench named**: the bench emulator runs *inside* the ``damper_bridge_node`` process, on a
  python-can ``virtual`` channel.  A virtual bus connects only buses of one process, and a
  multicast bus would leave the machine, so the emulator cannot be a separate process here.
  The node passes its ``emulator.*`` parameters (with the prefix removed) to
  :class:`~panto_ros.bench.emulator.BenchEmulator` and the rest to
  :class:`~panto_ros.bench.bridge.BenchBridge` (:func:`split_node_parameters` does the split),
  and steps the emulator in its own 1 kHz loop right after each bridge cycle, over as many
  periods as the loop advanced (wall time, like a real bench).
"""
from __future__ import annotations

import argparse
import os
from typing import Any, Mapping

from panto_ros.errors import ParameterError

#: Modules of the console scripts ``damper_bridge_node`` / ``bench_emulator`` (setup.py).
BRIDGE_NODE_MODULE = 'panto_ros.nodes.damper_bridge_node'
EMULATOR_NODE_MODULE = 'panto_ros.bench.emulator'
#: Virtual channel of the in-process emulator.
EMBEDDED_CHANNEL = 'panto_hil'
#: Prefix of the emulator's parameters on the bridge node.
EMULATOR_PREFIX = 'emulator.'
#: CAN trace of every ``panto launch hil`` run, in its output folder (candump format).
DEFAULT_TRACE = 'bench_can.log'
#: ``panto launch hil`` fault-injection options -> emulator parameter (probabilities, 0..0.5).
INJECT_PROBABILITIES = {
    'inject_rx_drop': 'inject.rx_drop_probability',
    'inject_tx_drop': 'inject.tx_drop_probability',
    'inject_crc': 'inject.tx_crc_error_probability',
    'inject_counter_jump': 'inject.tx_counter_jump_probability',
}
#: ... -> emulator parameter (seconds after the bench first went ACTIVE).
INJECT_TIMES = {
    'inject_stroke_freeze': 'inject.stroke_freeze_after_s',
    'inject_force_stuck': 'inject.force_stuck_after_s',
    'inject_valve_stuck': 'inject.valve_stuck_after_s',
}


def add_hil_arguments(p: argparse.ArgumentParser) -> None:
    """The bench's options of ``panto launch hil``: CAN trace and fault injection."""
    p.add_argument('--bench-lockstep', action='store_true',
                   help='hil, emulated bench, --mode lockstep: the bench steps once per request on '
                        'its own clock (a repeatable run; damper_bridge_node lockstep)')
    p.add_argument('--can-trace', default=None, metavar='FILE',
                   help=f'hil: record every CAN frame (format by extension: .log candump, .asc, '
                        f".blf, .csv, .trc); default OUT/{DEFAULT_TRACE}; '' = none")
    g = p.add_argument_group('hil fault injection (emulated bench only; each fault latches a '
                             'named bridge fault, see docs/bench.md)')
    for opt, what in (('rx-drop', 'the bench drops a HOST_CMD'),
                      ('tx-drop', 'a bench feedback frame is not sent'),
                      ('crc', 'a bench feedback frame has a bad CRC'),
                      ('counter-jump', 'a bench feedback frame skips 7 alive counts')):
        g.add_argument(f'--inject-{opt}', type=float, default=0.0, metavar='P',
                       help=f'probability (0..0.5) that {what}')
    for opt, what in (('stroke-freeze', 'the stroke sensor freezes'),
                      ('force-stuck', 'the load cell sticks'),
                      ('valve-stuck', 'the servo valve stops following')):
        g.add_argument(f'--inject-{opt}', type=float, default=-1.0, metavar='T',
                       help=f'{what} T s after the bench went ACTIVE (frames stay valid)')


def _injection(args: argparse.Namespace) -> dict[str, Any]:
    """Emulator parameters of the ``--inject-*`` options that are set (checked)."""
    out: dict[str, Any] = {}
    for attr, key in INJECT_PROBABILITIES.items():
        value = float(getattr(args, attr, 0.0) or 0.0)
        if not 0.0 <= value <= 0.5:
            raise ParameterError('--' + attr.replace('_', '-'), value, 'must be a probability '
                                 'in 0..0.5')
        if value:
            out[EMULATOR_PREFIX + key] = value
    for attr, key in INJECT_TIMES.items():
        value = float(getattr(args, attr, -1.0))
        if value != value:
            raise ParameterError('--' + attr.replace('_', '-'), value, 'must be a number')
        if value >= 0.0:
            out[EMULATOR_PREFIX + key] = value
    return out


def hil_processes(args: argparse.Namespace, out: str = '') -> list[tuple[str, str, dict[str, Any]]]:
    """``(name, module, parameters)`` of the bench processes of the HIL graph.

    Parameters
    ----------
    args : argparse.Namespace
        ``panto launch`` arguments: ``bench_interface``, ``bench_channel``,
        ``emulator_delay`` [s], ``compensation``, ``case``, ``params_file``, ``can_trace``,
        ``bench_lockstep`` (with ``mode``) and the ``inject_*`` options of
        :func:`add_hil_arguments`.
    out : str
        Output folder of the run (the default CAN trace goes there).

    Returns
    -------
    list of tuple
        Parameters use dotted ROS names (``can.interface``, ``emulator.actuator...``).

    Raises
    ------
    ParameterError
        A bench interface without a channel, a negative emulator delay, fault injection or a
        lockstep bench on a real bench, a lockstep bench in realtime mode, or an injection
        value out of range.
    """
    interface = getattr(args, 'bench_interface', '') or ''
    channel = getattr(args, 'bench_channel', '') or ''
    delay = float(getattr(args, 'emulator_delay', 0.0) or 0.0)
    if not 0.0 <= delay <= 1.0:
        raise ParameterError('--emulator-delay', delay, 'must be in 0..1 s')
    bridge: dict[str, Any] = {'compensation.enabled': bool(getattr(args, 'compensation', False))}
    trace = getattr(args, 'can_trace', None)
    if trace is None:
        trace = os.path.join(out, DEFAULT_TRACE) if out else ''
    if trace:
        bridge['trace.path'] = os.path.abspath(trace)
    inject = _injection(args)
    lockstep = bool(getattr(args, 'bench_lockstep', False))
    if lockstep and getattr(args, 'mode', 'lockstep') != 'lockstep':
        raise ParameterError('--bench-lockstep', getattr(args, 'mode', ''),
                             'a bench stepped per request needs --mode lockstep')
    if lockstep and interface:
        raise ParameterError('--bench-lockstep', interface, 'a real bench keeps wall time: '
                             'only the emulated bench (no --bench-interface) steps per request')
    if interface:
        if not channel:
            raise ParameterError('--bench-channel', channel,
                                 f'bench interface {interface!r} needs a channel')
        if inject or delay:
            raise ParameterError('--inject-*/--emulator-delay', sorted(inject) or delay,
                                 'fault injection needs the emulated bench (no --bench-interface)')
        bridge.update({'can.interface': interface, 'can.channel': channel})
        return [('damper_bridge_node', BRIDGE_NODE_MODULE, bridge)]
    bridge.update(inject)
    if lockstep:
        bridge['lockstep'] = True
    bridge.update({'can.interface': 'virtual', 'can.channel': EMBEDDED_CHANNEL,
                   'emulator.enabled': True,
                   'emulator.can.interface': 'virtual', 'emulator.can.channel': EMBEDDED_CHANNEL,
                   'emulator.actuator.transport_delay_s': delay})
    case = getattr(args, 'case', None)
    if case:
        bridge['emulator.damper.case'] = int(case)
    params_file = getattr(args, 'params_file', '') or ''
    if params_file:
        bridge['emulator.damper.params_file'] = params_file
    return [('damper_bridge_node', BRIDGE_NODE_MODULE, bridge)]


def split_node_parameters(params: Mapping[str, Any]
                          ) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Split flat node parameters into ``(bridge, emulator)``; emulator ``None`` if disabled.

    ``emulator.enabled`` (bool) switches the in-process emulator on; every other
    ``emulator.<key>`` becomes ``<key>`` of the emulator parameters.
    """
    bridge: dict[str, Any] = {}
    emulator: dict[str, Any] = {}
    enabled = False
    for key, value in params.items():
        if key == f'{EMULATOR_PREFIX}enabled':
            enabled = bool(value)
        elif key.startswith(EMULATOR_PREFIX):
            emulator[key[len(EMULATOR_PREFIX):]] = value
        else:
            bridge[key] = value
    return bridge, (emulator if enabled else None)
