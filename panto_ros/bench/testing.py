"""Test support for the bench: lock-step rig, bus sniffer, leaked-bus guard, CAN test settings.

Used by ``test/test_bench_*.py`` and usable from node tests.  Needs python-can and cantools
only (no numpy, no ROS).

* :func:`can_test_settings` reads ``PANTO_CAN_INTERFACE`` (default ``virtual``) and
  ``PANTO_CAN_CHANNEL`` (default: a fresh unique channel for ``virtual``, ``vcan0`` otherwise),
  so the same tests run on python-can's virtual bus or on SocketCAN.
* :class:`LockstepRig` puts a :class:`~panto_ros.bench.bridge.BenchBridge`, a
  :class:`~panto_ros.bench.emulator.BenchEmulator`, a :class:`Sniffer` and an injector bus on
  one channel and steps bridge and emulator alternately, waiting each time until the other side
  has received every frame (so results do not depend on thread scheduling).
* :func:`bus_leak_guard` fails if a ``can.BusABC`` created inside it is still open at the end.
"""
from __future__ import annotations

import contextlib
import copy
import itertools
import os
import threading
from typing import Any, Callable, Iterator, Mapping

import can

from panto_ros.bench.bridge import BenchBridge, BridgeCommand
from panto_ros.bench.canio import BusConfig, CanEndpoint
from panto_ros.bench.emulator import BenchEmulator

ENV_INTERFACE = 'PANTO_CAN_INTERFACE'
ENV_CHANNEL = 'PANTO_CAN_CHANNEL'

_channel_ids = itertools.count()


def can_test_settings(name: str = 'test') -> dict[str, Any]:
    """``{'interface': ..., 'channel': ...}`` for a test, from the environment.

    Parameters
    ----------
    name : str
        Used in the unique virtual channel name.
    """
    interface = os.environ.get(ENV_INTERFACE, 'virtual')
    channel = os.environ.get(ENV_CHANNEL)
    if not channel:
        channel = (f'panto-{name}-{os.getpid()}-{next(_channel_ids)}' if interface == 'virtual'
                   else 'vcan0')
    return {'interface': interface, 'channel': channel}


def merge_params(base: Mapping[str, Any], extra: Mapping[str, Any] | None) -> dict[str, Any]:
    """Deep merge of nested parameter dicts (``extra`` wins); neither input is modified."""
    out = copy.deepcopy(dict(base))
    for key, value in (extra or {}).items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = merge_params(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


class Sniffer:
    """A receive-only bus on the channel that records every frame (for inspection)."""

    def __init__(self, interface: str, channel: str) -> None:
        self._endpoint = CanEndpoint(BusConfig(interface, channel, 1_000_000))
        self._endpoint.rx._maxlen = 10_000_000
        self.frames: list[can.Message] = []

    def collect(self) -> list[can.Message]:
        """Move queued frames into :attr:`frames`; return the new ones."""
        new = self._endpoint.rx.drain()
        self.frames.extend(new)
        return new

    def wait_received(self, count: int, timeout: float) -> bool:
        """Block until ``count`` frames have been received in total."""
        return self._endpoint.rx.wait_received(count, timeout)

    @property
    def received(self) -> int:
        return self._endpoint.rx.received

    def close(self) -> None:
        """Collect what is left and shut the bus down."""
        self.collect()
        self._endpoint.close()


class LockstepRig:
    """Bridge + emulator + sniffer + injector on one channel, stepped in lock-step.

    Parameters
    ----------
    bridge_params, emulator_params : mapping
        Parameters; their ``can`` section is overridden with ``interface``/``channel``.
    interface, channel : str
        Where to run (see :func:`can_test_settings`).
    t0 : float
        Host clock start [s] (the emulator clock starts at 0: the two are independent).
    sync_timeout_s : float
        How long to wait for a frame to arrive before failing.
    damper : object, optional
        Damper for the emulator.
    """

    def __init__(self, bridge_params: Mapping[str, Any], emulator_params: Mapping[str, Any], *,
                 interface: str, channel: str, t0: float = 100.0, sync_timeout_s: float = 2.0,
                 damper: Any = None) -> None:
        can_cfg = {'interface': interface, 'channel': channel}
        self._bridge_params = {**bridge_params, 'can': {**bridge_params.get('can', {}),
                                                        **can_cfg}}
        self._emu_params = {**emulator_params, 'can': {**emulator_params.get('can', {}),
                                                       **can_cfg}}
        self.interface, self.channel = interface, channel
        self.t0 = t0
        self.sync_timeout_s = sync_timeout_s
        self._damper = damper
        self.k = 0
        self.emulator: BenchEmulator | None = None
        self.bridge: BenchBridge | None = None
        self.sniffer: Sniffer | None = None
        self._injector: CanEndpoint | None = None
        self.commands: list[BridgeCommand] = []

    def __enter__(self) -> LockstepRig:
        try:
            self.sniffer = Sniffer(self.interface, self.channel)
            self._injector = CanEndpoint(BusConfig(self.interface, self.channel, 1_000_000))
            self.emulator = BenchEmulator(self._emu_params, damper=self._damper)
            self.bridge = BenchBridge(self._bridge_params)
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close everything (idempotent)."""
        for item in (self.bridge, self.emulator, self._injector, self.sniffer):
            if item is not None:
                item.close()

    # ---- stepping ----------------------------------------------------------------------------

    @property
    def dt(self) -> float:
        assert self.bridge is not None
        return self.bridge.p['cycle_period_s']

    @property
    def t(self) -> float:
        """Host time of the next tick [s]."""
        return self.t0 + self.k * self.dt

    def _wait(self, what: str, ok: Callable[[float], bool]) -> None:
        if not ok(self.sync_timeout_s):
            raise TimeoutError(f'lock-step sync: {what} did not receive every frame within '
                               f'{self.sync_timeout_s} s')

    def _injected(self) -> int:
        return 0 if self._injector is None else self._injector.tx_frames

    def tick(self, stroke_m: float = 0.0, velocity_m_s: float = 0.0, *,
             run_bridge: bool = True, run_emulator: bool = True) -> BridgeCommand | None:
        """One cycle: bridge update, emulator step (each optional), in lock-step.

        Returns
        -------
        BridgeCommand or None
            The bridge's command (``None`` if the bridge was skipped).
        """
        bridge, emu = self.bridge, self.emulator
        assert bridge is not None and emu is not None
        cmd = None
        if run_bridge:
            cmd = bridge.update(self.t, stroke_m, velocity_m_s)
            self.commands.append(cmd)
        if run_emulator:
            expected = bridge.tx_frame_count + self._injected()
            self._wait('emulator', lambda tmo: emu.wait_for_rx(expected, tmo))
            emu.step()
        expected = emu.tx_frame_count + self._injected()
        self._wait('bridge', lambda tmo: bridge.wait_for_rx(expected, tmo))
        self.k += 1
        if self.k % 256 == 0:
            self.collect()
        return cmd

    def run(self, n: int, target: Callable[[float], tuple[float, float]] | None = None,
            **kwargs: Any) -> list[BridgeCommand | None]:
        """``n`` ticks with ``target(t) -> (stroke, velocity)`` (default 0, 0)."""
        out = []
        for _ in range(n):
            s, v = target(self.t) if target is not None else (0.0, 0.0)
            out.append(self.tick(s, v, **kwargs))
        return out

    def run_until(self, predicate: Callable[[], bool], max_ticks: int,
                  target: Callable[[float], tuple[float, float]] | None = None) -> int:
        """Tick until ``predicate()``; return the number of ticks (raise after ``max_ticks``)."""
        for i in range(max_ticks):
            if predicate():
                return i
            s, v = target(self.t) if target is not None else (0.0, 0.0)
            self.tick(s, v)
        if predicate():
            return max_ticks
        raise AssertionError(f'condition not reached within {max_ticks} ticks')

    def inject(self, arbitration_id: int, data: bytes, *, is_extended_id: bool = False,
               dlc: int | None = None) -> None:
        """Send a raw frame from the injector bus (bridge, emulator and sniffer receive it)."""
        assert self._injector is not None
        msg = can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=is_extended_id,
                          dlc=dlc)
        with self._injector._tx_lock:
            self._injector.bus.send(msg)
            self._injector.tx_frames += 1

    def collect(self) -> list[can.Message]:
        """Every frame seen on the bus so far (sniffer)."""
        assert self.sniffer is not None
        self.sniffer.collect()
        return self.sniffer.frames

    def all_frames(self) -> list[can.Message]:
        """Every frame on the bus, after waiting until the sniffer has them all."""
        assert self.sniffer is not None and self.bridge is not None and self.emulator is not None
        total = self.bridge.tx_frame_count + self.emulator.tx_frame_count + self._injected()
        if not self.sniffer.wait_received(total, self.sync_timeout_s):
            raise TimeoutError('sniffer did not receive every frame')
        return self.collect()


@contextlib.contextmanager
def rig_factory(name: str, bridge_defaults: Mapping[str, Any],
                emulator_defaults: Mapping[str, Any]) -> Iterator[Callable[..., LockstepRig]]:
    """``make(bridge=None, emulator=None, **rig_kwargs)`` -> an entered :class:`LockstepRig`.

    Parameters are deep-merged into the defaults (:func:`merge_params`); every rig made is
    closed when the context ends (a pytest fixture yields ``make`` from inside it).
    """
    rigs: list[LockstepRig] = []

    def make(bridge: Mapping[str, Any] | None = None,
             emulator: Mapping[str, Any] | None = None, **kwargs: Any) -> LockstepRig:
        rig = LockstepRig(merge_params(bridge_defaults, bridge),
                          merge_params(emulator_defaults, emulator), **can_test_settings(name),
                          **kwargs)
        rigs.append(rig)
        return rig.__enter__()

    try:
        yield make
    finally:
        for rig in rigs:
            rig.close()


@contextlib.contextmanager
def bus_leak_guard() -> Iterator[list[can.BusABC]]:
    """Track every ``can.BusABC`` created inside; raise ``AssertionError`` if any is left open.

    Leaked buses are shut down before raising, and notifier threads still running are reported.
    """
    created: list[can.BusABC] = []
    original = can.BusABC.__init__

    def tracking_init(self: can.BusABC, *args: Any, **kwargs: Any) -> None:
        original(self, *args, **kwargs)
        created.append(self)

    can.BusABC.__init__ = tracking_init  # type: ignore[method-assign]
    try:
        yield created
    finally:
        can.BusABC.__init__ = original  # type: ignore[method-assign]
    leaked = [bus for bus in created if not getattr(bus, '_is_shutdown', True)]
    for bus in leaked:
        bus.shutdown()
    threads = [th.name for th in threading.enumerate()
               if th.name.startswith('Notifier') and any(
                   str(getattr(bus, 'channel_info', '')) in th.name for bus in created)]
    if leaked:
        names = ', '.join(str(getattr(bus, 'channel_info', bus)) for bus in leaked)
        raise AssertionError(f'{len(leaked)} CAN bus(es) left open: {names}')
    if threads:
        raise AssertionError(f'notifier threads still running: {threads}')
