"""The bench's part of the HIL node graph (used by ``panto launch hil``, :mod:`panto_ros.launcher`).

Two cases:

* **a real bench** (``--bench-interface socketcan --bench-channel can0``): one process,
  ``damper_bridge_node``, on that bus;
* **no bench named**: the bench emulator runs *inside* the ``damper_bridge_node`` process, on a
  python-can ``virtual`` channel.  A virtual bus connects only buses of one process, and a
  multicast bus would leave the machine, so the emulator cannot be a separate process here.
  The node passes its ``emulator.*`` parameters (with the prefix removed) to
  :class:`~panto_ros.bench.emulator.BenchEmulator` and the rest to
  :class:`~panto_ros.bench.bridge.BenchBridge`, and steps the emulator with
  :meth:`~panto_ros.bench.emulator.BenchEmulator.run` in a thread of its own
  (:func:`split_node_parameters` does the split).
"""
from __future__ import annotations

import argparse
from typing import Any, Mapping

#: Node modules (console scripts ``damper_bridge_node`` / ``bench_emulator`` in setup.py).
BRIDGE_NODE_MODULE = 'panto_ros.nodes.damper_bridge_node'
EMULATOR_NODE_MODULE = 'panto_ros.nodes.bench_emulator'
#: Virtual channel of the in-process emulator.
EMBEDDED_CHANNEL = 'panto_hil'
#: Prefix of the emulator's parameters on the bridge node.
EMULATOR_PREFIX = 'emulator.'


def hil_processes(args: argparse.Namespace) -> list[tuple[str, str, dict[str, Any]]]:
    """``(name, module, parameters)`` of the bench processes of the HIL graph.

    Parameters
    ----------
    args : argparse.Namespace
        ``panto launch`` arguments: ``bench_interface``, ``bench_channel``,
        ``emulator_delay`` [s], ``compensation``, ``case``, ``params_file``.

    Returns
    -------
    list of tuple
        Parameters use dotted ROS names (``can.interface``, ``emulator.actuator...``).

    Raises
    ------
    ValueError
        A bench interface without a channel, or a negative emulator delay.
    """
    interface = getattr(args, 'bench_interface', '') or ''
    channel = getattr(args, 'bench_channel', '') or ''
    delay = float(getattr(args, 'emulator_delay', 0.0) or 0.0)
    if delay < 0.0:
        raise ValueError(f'emulator_delay = {delay!r}: must be >= 0 s')
    bridge: dict[str, Any] = {'compensation.enabled': bool(getattr(args, 'compensation', False))}
    if interface:
        if not channel:
            raise ValueError(f'bench interface {interface!r} needs a channel (--bench-channel)')
        bridge.update({'can.interface': interface, 'can.channel': channel})
        return [('damper_bridge_node', BRIDGE_NODE_MODULE, bridge)]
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
