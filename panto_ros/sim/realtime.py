"""A wall-clock periodic loop with absolute deadlines, and its timing statistics.

The 1 kHz loop of sim_node (realtime mode) and of the bench bridge run here: the next deadline is
``t_start + (k + 1) * period`` -- never "now + period" -- so lateness does not accumulate into
drift. The loop sleeps coarsely with ``time.sleep`` -- or, given ``idle``, waits for its inputs
there (a :class:`~panto_ros.middleware.base.ThreadExecutor`'s ``spin_once``, so an answer that
arrives between ticks wakes this thread and is taken at once) -- and spins the last ``spin_s``
(default 0.3 ms) for precision, polling ``idle(0)`` while it spins -- and at least once per
tick, so a loop running late still takes its inputs. Overruns (a tick that starts more than one period late) are counted; if
the loop falls more than ``max_lag`` periods behind, it skips the missed deadlines and counts
them, rather than running a burst of catch-up ticks.
"""
from __future__ import annotations

import gc
import math
import sys
import threading
import time
from typing import Callable, Sequence

import numpy as np


SWITCH_INTERVAL_S = 1e-4
"""GIL switch interval set while a periodic loop runs [s] (see :meth:`PeriodicLoop.start`)."""
TIMER_SLACK_NS = 1000
"""Timer slack of the loop thread [ns] (Linux ``PR_SET_TIMERSLACK``; the default is 50 us)."""


def freeze_startup_objects() -> None:
    """Before a 1 kHz loop: collect once and move every object allocated so far (modules, model,
    tables) out of the cyclic garbage collector's generations (``gc.freeze``), so that a
    collection during the run does not walk them (a multi-ms pause otherwise)."""
    gc.collect()
    gc.freeze()


def _sleep(timeout_s: float) -> None:
    """The default ``idle`` of :class:`PeriodicLoop`: sleep, or return at once for 0 (spin)."""
    if timeout_s > 0.0:
        time.sleep(timeout_s)


def set_timer_slack(ns: int = TIMER_SLACK_NS) -> bool:
    """Let the calling thread's timed sleeps and waits end within ``ns`` of their deadline.

    Linux coalesces the wake-ups of normal (non-RT) threads by up to 50 us; measured here, a
    0.4 ms sleep overshot by 145 us (median) with that slack and 78 us with 1 us.  Returns False
    where this is not Linux or the call fails (nothing changes then).
    """
    if not sys.platform.startswith('linux'):
        return False
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(29, int(ns), 0, 0, 0) == 0    # PR_SET_TIMERSLACK
    except (OSError, AttributeError):
        return False


class TimingStats:
    """Ring buffer of tick periods and wake-up lateness [s], with summary statistics."""

    def __init__(self, capacity: int = 120_000) -> None:
        self.capacity = capacity
        self.periods: list[float] = []
        self.lateness: list[float] = []
        self.overruns = 0
        self.skipped = 0
        self.ticks = 0

    def add(self, period: float, late: float) -> None:
        if len(self.periods) >= self.capacity:
            del self.periods[: self.capacity // 10]
            del self.lateness[: self.capacity // 10]
        self.periods.append(period)
        self.lateness.append(late)

    @staticmethod
    def _pct(values: Sequence[float], q: float, presorted: bool = False) -> float:
        """Nearest-rank percentile: element round(q/100 (n-1)) of the sorted values."""
        if len(values) == 0:
            return math.nan
        v = values if presorted else sorted(values)
        return float(v[min(len(v) - 1, int(round(q / 100.0 * (len(v) - 1))))])

    def summary(self, nominal: float, last: int | None = None) -> dict[str, float]:
        """Mean/p50/p99/max period [s], p99 |period error| [s], lateness p50/p99 [s], counters.

        ``last``: only the most recent ``last`` ticks (the 10 Hz diagnostics use a window, so
        their cost -- sorting -- does not grow with the run and stall the loop).
        """
        # numpy sorts: this runs in (or next to) a 1 kHz loop, and Python sorts of a 1 s window
        # cost about a millisecond
        p = np.asarray(self.periods if last is None else self.periods[-last:], dtype=float)
        ps = np.sort(p)
        err = np.sort(np.abs(p - nominal))
        late = np.sort(np.asarray(self.lateness[-len(p):] if len(p) else [], dtype=float))
        return {
            'ticks': self.ticks, 'overruns': self.overruns, 'skipped': self.skipped,
            'period_mean': float(p.mean()) if len(p) else math.nan,
            'period_p50': self._pct(ps, 50, True), 'period_p99': self._pct(ps, 99, True),
            'period_max': float(ps[-1]) if len(p) else math.nan,
            'period_error_p99': self._pct(err, 99, True),
            'lateness_p50': self._pct(late, 50, True), 'lateness_p99': self._pct(late, 99, True),
        }


class InputWatchdog:
    """Staleness of an awaited input in a periodic loop (sim_node's damper-force watchdog).

    ``stale(now, last)``: has the input (last arrival ``last`` [s], same clock as ``now``) been
    missing for more than ``timeout_s``, counted from the loop's first call? The answer a loop
    starts with comes from before it started (a start-up handshake); on a loaded host the loop
    thread's start alone took more than 20 ms, so counting from that answer safe-stopped every
    realtime run at t = 0. The first call is never stale; it marks the loop's first request.
    """

    __slots__ = ('timeout_s', 'first_s')

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = float(timeout_s)
        self.first_s = 0.0

    def stale(self, now: float, last: float) -> bool:
        if not self.first_s:
            self.first_s = now
            return False
        return now - max(last, self.first_s) > self.timeout_s


class PeriodicLoop:
    """Call ``tick(k)`` every ``period`` seconds of wall time in a dedicated thread.

    Parameters
    ----------
    period : float
        [s], e.g. 1e-3.
    tick : callable
        ``tick(k) -> bool``; return False to stop the loop.
    spin_s : float
        Busy-wait the last ``spin_s`` seconds before a deadline [s].
    max_lag : int
        Deadlines behind which the loop resynchronises (skipping, and counting, the missed ones).
    idle : callable, optional
        ``idle(timeout_s)``: waits at most ``timeout_s`` (returning early when work arrived) and
        does that work; called between ticks, with 0 while spinning and at least once before
        every tick. Default: sleep.
    """

    def __init__(self, period: float, tick: Callable[[int], bool], spin_s: float = 3e-4,
                 max_lag: int = 5, name: str = 'panto-1kHz',
                 idle: Callable[[float], object] | None = None) -> None:
        if not period > 0:
            raise ValueError(f'period {period!r} must be > 0')
        self.period = period
        self.tick = tick
        self.spin_s = spin_s
        self.max_lag = max_lag
        self.idle = idle or _sleep
        self.stats = TimingStats()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.error: BaseException | None = None

    def start(self) -> 'PeriodicLoop':
        # The interpreter hands the GIL to a waiting thread only every switch interval (5 ms by
        # default): a loop thread woken at its deadline would wait up to 5 ms for a callback
        # thread. 0.1 ms bounds that hand-off at a small cost in throughput.
        if sys.getswitchinterval() > SWITCH_INTERVAL_S:
            sys.setswitchinterval(SWITCH_INTERVAL_S)
        freeze_startup_objects()
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _run(self) -> None:
        set_timer_slack()
        period, stats, clock, idle = self.period, self.stats, time.perf_counter, self.idle
        t0 = clock()
        k = 0
        last = t0
        try:
            while not self._stop.is_set():
                deadline = t0 + k * period
                now = clock()
                rest = deadline - now - self.spin_s
                while rest > 0:
                    idle(rest)
                    rest = deadline - clock() - self.spin_s
                idle(0.0)                   # at least once: a late loop must still take inputs
                while clock() < deadline:
                    idle(0.0)
                now = clock()
                late = now - deadline
                if late > period:
                    stats.overruns += 1
                    if late > self.max_lag * period:
                        missed = int(late / period)
                        stats.skipped += missed
                        k += missed
                if k > 0:
                    stats.add(now - last, late)
                last = now
                stats.ticks += 1
                if not self.tick(k):
                    break
                k += 1
        except BaseException as err:  # reported to the owner, who logs it
            self.error = err
