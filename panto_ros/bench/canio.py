"""CAN I/O shared by the bridge and the emulator: bus opening, RX queue, loop pacing.

* :func:`open_bus` is the only place that creates a ``can.Bus``: interface, channel and bitrate
  come from parameters, ``ignore_config=True`` so a stray ``~/.canrc`` or ``CAN_*`` environment
  variable cannot reconfigure the bench.  Driver errors become
  :class:`~panto_ros.errors.BenchInitializationError` (cause kept).
* :class:`CanEndpoint` owns one bus and its ``can.Notifier``; received frames go into an
  :class:`RxQueue` (a ``can.Listener``) that the control loop drains once per cycle, so all
  protocol state lives in one thread.  ``close()`` is idempotent and stops the notifier before
  shutting the bus down.
* :func:`run_periodic` paces a step function to absolute deadlines (no drift) and counts
  overruns; :class:`Throttle` rate-limits log messages in 1 kHz paths.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import logging
import threading
import time
from typing import Any, Callable

import can

from panto_ros.errors import BenchInitializationError, BenchOperationError

_log = logging.getLogger(__name__)

#: How long the notifier thread blocks in ``recv`` [s]; bounds the time ``close()`` waits.
NOTIFIER_TIMEOUT_S = 0.02


class Throttle:
    """Log a message at most once per ``period_s`` per key, with the count of suppressed ones.

    Parameters
    ----------
    logger : logging.Logger
        Target logger.
    period_s : float
        Minimum interval between two messages of one key [s] (wall clock).
    """

    def __init__(self, logger: logging.Logger, period_s: float = 1.0) -> None:
        self.logger = logger
        self.period_s = period_s
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def log(self, level: int, key: str, msg: str) -> None:
        """Emit ``msg`` under ``key`` unless one was emitted less than ``period_s`` ago."""
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self.period_s:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        skipped = self._suppressed.pop(key, 0)
        self._last[key] = now
        if skipped:
            msg = f'{msg} (+{skipped} similar suppressed)'
        self.logger.log(level, msg)


class RxQueue(can.Listener):
    """A ``can.Listener`` that queues frames for the control loop and counts them.

    Parameters
    ----------
    maxlen : int
        Queue bound; on overflow the oldest frame is dropped and counted.
    """

    def __init__(self, maxlen: int = 4096) -> None:
        self._queue: deque[can.Message] = deque()
        self._maxlen = maxlen
        self._cond = threading.Condition()
        self.received = 0
        self.overflow = 0
        self.errors = 0
        self.last_error: str | None = None

    def on_message_received(self, msg: can.Message) -> None:
        """Called by the notifier thread for every frame."""
        with self._cond:
            if len(self._queue) >= self._maxlen:
                self._queue.popleft()
                self.overflow += 1
            self._queue.append(msg)
            self.received += 1
            self._cond.notify_all()

    def on_error(self, exc: Exception) -> None:
        """Called by the notifier thread when ``recv`` raised; counted, the loop decides."""
        with self._cond:
            self.errors += 1
            self.last_error = f'{type(exc).__name__}: {exc}'
            self._cond.notify_all()

    def drain(self) -> list[can.Message]:
        """Remove and return every queued frame, oldest first."""
        with self._cond:
            frames = list(self._queue)
            self._queue.clear()
        return frames

    def wait_received(self, count: int, timeout: float) -> bool:
        """Block until ``received >= count`` (for lock-step simulation); ``False`` on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: self.received >= count, timeout)


@dataclass(frozen=True)
class BusConfig:
    """How to open the bus (all from parameters)."""

    interface: str
    channel: str
    bitrate: int
    receive_own_messages: bool = False
    tx_timeout_s: float = 0.0


def open_bus(config: BusConfig) -> can.BusABC:
    """Open a CAN bus with ``can.Bus(..., ignore_config=True)``.

    Parameters
    ----------
    config : BusConfig
        Interface name (e.g. ``'socketcan'``, ``'virtual'``, ``'pcan'``), channel, bitrate [bit/s].

    Returns
    -------
    can.BusABC

    Raises
    ------
    BenchInitializationError
        If python-can cannot open it (unknown interface, missing driver, no such device).
    """
    try:
        return can.Bus(interface=config.interface, channel=config.channel,
                       bitrate=config.bitrate, receive_own_messages=config.receive_own_messages,
                       ignore_config=True)
    except (can.CanError, OSError, ImportError, ValueError, TypeError, NotImplementedError
            ) as err:
        raise BenchInitializationError(
            f'cannot open CAN bus interface={config.interface!r} channel={config.channel!r} '
            f'bitrate={config.bitrate}: {err}') from err


class CanEndpoint:
    """One open bus with a notifier feeding an :class:`RxQueue`.

    Parameters
    ----------
    config : BusConfig
        Bus settings.
    trace : str, optional
        Write every frame sent and received to this file
        (:class:`~panto_ros.bench.trace.CanTrace`, format by extension); '' = no trace.

    Raises
    ------
    BenchInitializationError
        If the bus or the trace file cannot be opened.
    """

    def __init__(self, config: BusConfig, trace: str = '') -> None:
        self.config = config
        self.rx = RxQueue()
        self.tx_frames = 0
        self.tx_errors = 0
        self.tx_consecutive_errors = 0
        self.last_tx_error: str | None = None
        self._tx_lock = threading.Lock()
        self._closed = False
        self._notifier: can.Notifier | None = None
        self.trace = None
        if trace:
            from panto_ros.bench.trace import CanTrace
            self.trace = CanTrace(trace, str(config.channel))
        try:
            self.bus = open_bus(config)
        except BaseException:
            if self.trace is not None:
                self.trace.stop()
            raise
        listeners: list[can.Listener] = [self.rx] + ([self.trace] if self.trace else [])
        try:
            self._notifier = can.Notifier(self.bus, listeners, timeout=NOTIFIER_TIMEOUT_S)
        except BaseException:
            self.bus.shutdown()
            if self.trace is not None:
                self.trace.stop()
            self._closed = True
            raise

    def send(self, arbitration_id: int, data: bytes) -> bool:
        """Transmit one classic standard-ID data frame; ``False`` (counted) if the driver failed.

        Thread-safe (the e-stop may be sent from another thread).
        """
        msg = can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False,
                          is_fd=False)
        with self._tx_lock:
            if self._closed:
                return False
            try:
                self.bus.send(msg, timeout=self.config.tx_timeout_s)
            except (can.CanError, OSError, ValueError) as err:
                self.tx_errors += 1
                self.tx_consecutive_errors += 1
                self.last_tx_error = f'{type(err).__name__}: {err}'
                return False
            self.tx_frames += 1
            self.tx_consecutive_errors = 0
            if self.trace is not None:
                self.trace.sent(msg)
            return True

    def bus_state(self) -> str:
        """``'active'``, ``'passive'``, ``'error'`` (bus-off) or ``'unknown'``."""
        try:
            state = self.bus.state
        except (NotImplementedError, can.CanError, OSError, AttributeError):
            return 'unknown'
        return {can.BusState.ACTIVE: 'active', can.BusState.PASSIVE: 'passive',
                can.BusState.ERROR: 'error'}.get(state, 'unknown')

    @property
    def notifier_alive(self) -> bool:
        """``False`` if the RX thread stopped on an unhandled driver exception."""
        notifier = self._notifier
        return notifier is not None and getattr(notifier, 'exception', None) is None

    def close(self) -> None:
        """Stop the notifier and shut the bus down (idempotent)."""
        with self._tx_lock:
            if self._closed:
                return
            self._closed = True
        try:
            if self._notifier is not None:
                self._notifier.stop(timeout=1.0)
        finally:
            self.bus.shutdown()
            if self.trace is not None:
                self.trace.stop()

    @property
    def closed(self) -> bool:
        return self._closed


@dataclass
class LoopStats:
    """Statistics of :func:`run_periodic`."""

    cycles: int = 0
    overruns: int = 0
    max_lateness_s: float = 0.0
    resyncs: int = 0


def run_periodic(step: Callable[[float], Any], period_s: float, stop: threading.Event,
                 duration_s: float | None = None, max_lateness_s: float | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep,
                 logger: logging.Logger | None = None) -> LoopStats:
    """Call ``step(now)`` every ``period_s`` to absolute deadlines until ``stop`` is set.

    A cycle that starts more than one period after its deadline (a missed cycle) counts as an
    overrun; when lateness exceeds ``max_lateness_s`` (default 5 periods) the schedule is
    re-anchored instead of catching up with a burst of cycles.

    Parameters
    ----------
    step : callable
        Called with the current clock value [s].
    period_s : float
        Period [s].
    stop : threading.Event
        Set to end the loop.
    duration_s : float, optional
        End after this long [s].
    max_lateness_s : float, optional
        Re-anchor threshold [s].
    clock, sleep : callable
        Time source and sleep (injectable for tests).
    logger : logging.Logger, optional
        Receives throttled overrun warnings.

    Returns
    -------
    LoopStats
    """
    stats = LoopStats()
    limit = 5.0 * period_s if max_lateness_s is None else max_lateness_s
    throttle = Throttle(logger or _log, 5.0)
    start = clock()
    deadline = start
    while not stop.is_set():
        now = clock()
        if duration_s is not None and now - start >= duration_s:
            break
        lateness = now - deadline
        if lateness > period_s:
            stats.overruns += 1
            stats.max_lateness_s = max(stats.max_lateness_s, lateness)
            if lateness > limit:
                stats.resyncs += 1
                throttle.log(logging.WARNING, 'late',
                             f'loop {lateness * 1e3:.1f} ms late; re-anchoring the schedule')
                deadline = now
        step(now)
        stats.cycles += 1
        deadline += period_s
        remaining = deadline - clock()
        if remaining > 0:
            sleep(remaining)
    return stats


class EndpointOwner:
    """Lifecycle shared by the bridge and the emulator: one CAN endpoint, closed idempotently.

    Subclasses set ``_endpoint`` when configured and ``_what`` (for error messages); usable as a
    context manager.
    """

    _endpoint: CanEndpoint | None = None
    _what = 'CAN device'

    def close(self) -> None:
        """Stop the notifier and shut the bus down (idempotent)."""
        endpoint, self._endpoint = self._endpoint, None
        if endpoint is not None:
            endpoint.close()

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def endpoint(self) -> CanEndpoint:
        """The open CAN endpoint.

        Raises
        ------
        BenchOperationError
            If not configured (or closed).
        """
        if self._endpoint is None:
            raise BenchOperationError(f'{self._what} is not configured (or closed)')
        return self._endpoint

    @property
    def tx_frame_count(self) -> int:
        """Frames handed to the driver."""
        return self.endpoint.tx_frames

    @property
    def rx_frame_count(self) -> int:
        """Frames received by the notifier (before any check)."""
        return self.endpoint.rx.received

    def wait_for_rx(self, count: int, timeout: float) -> bool:
        """Block until ``rx_frame_count >= count`` (lock-step simulation); ``False`` on timeout."""
        return self.endpoint.rx.wait_received(count, timeout)
