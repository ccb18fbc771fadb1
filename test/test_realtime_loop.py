"""The wall-clock periodic loop (sim/realtime.py): absolute deadlines, lag handling, idle work.

Bounds here are loose on purpose (a shared 2-core VM): they check behaviour -- no drift, skipping
instead of bursting, where idle work runs -- not the timing figures, which
``benchmarks/loop_timing.py`` measures.
"""
from __future__ import annotations

import threading
import time

import pytest

import sys

from panto_ros.sim.realtime import TIMER_SLACK_NS, InputWatchdog, PeriodicLoop, TimingStats


def run_loop(loop: PeriodicLoop, timeout_s: float = 10.0) -> None:
    loop.start()
    loop.join(timeout_s)
    assert not loop.running, 'loop did not stop'
    assert loop.error is None, loop.error


def test_ticks_follow_absolute_deadlines_without_drift() -> None:
    period, n = 2e-3, 300
    ticks: list[tuple[int, float]] = []

    def tick(k: int) -> bool:
        ticks.append((k, time.perf_counter()))
        if k % 10 == 7:
            time.sleep(1.5 * period)     # overruns its period: the next tick starts late ...
        return len(ticks) < n

    run_loop(PeriodicLoop(period, tick))
    (k0, t0), (k1, t1) = ticks[1], ticks[-1]
    # ... but later deadlines stay at t_start + k * period: the slope of start time over k is
    # the period (deadlines relative to the previous start would lose 0.5 period per overrun:
    # 5 % here)
    assert (t1 - t0) / (k1 - k0) == pytest.approx(period, rel=0.01)


def test_a_long_stall_skips_and_counts_the_missed_deadlines_instead_of_bursting() -> None:
    period = 1e-3
    ks: list[int] = []

    def tick(k: int) -> bool:
        ks.append(k)
        if len(ks) == 5:
            time.sleep(20 * period)      # far beyond max_lag = 5 periods
        return len(ks) < 10

    loop = PeriodicLoop(period, tick, max_lag=5)
    run_loop(loop)
    jumps = [b - a for a, b in zip(ks, ks[1:])]
    assert max(jumps) >= 15               # resynchronised: deadlines skipped, not replayed
    assert loop.stats.skipped >= 15 and loop.stats.overruns >= 1
    assert loop.stats.ticks == 10


def test_idle_replaces_the_sleep_and_runs_in_the_loop_thread() -> None:
    period = 2e-3
    timeouts: list[float] = []
    idle_threads: set[int] = set()
    ticks: list[int] = []

    def idle(timeout_s: float) -> None:
        idle_threads.add(threading.get_ident())
        timeouts.append(timeout_s)
        if timeout_s > 0:
            time.sleep(timeout_s / 3)    # returns early, as a wait that got a sample does

    def tick(k: int) -> bool:
        ticks.append(k)
        return len(ticks) < 50

    loop = PeriodicLoop(period, tick, idle=idle, spin_s=3e-4)
    run_loop(loop)
    assert idle_threads == {loop._thread.ident}
    waits = [t for t in timeouts if t > 0]
    assert waits and max(waits) <= period     # never asked to wait past the next deadline
    assert 0.0 in timeouts                     # polled while spinning the last spin_s
    assert len(waits) > len(ticks)             # an early return is followed by another wait


def test_a_loop_that_runs_late_still_calls_idle_before_every_tick() -> None:
    period = 1e-3
    events: list[str] = []

    def idle(timeout_s: float) -> None:
        events.append('idle')

    def tick(k: int) -> bool:
        events.append('tick')
        time.sleep(1.5 * period)         # always overruns: no time is left to wait in
        return events.count('tick') < 20

    run_loop(PeriodicLoop(period, tick, idle=idle))
    ticks = [i for i, e in enumerate(events) if e == 'tick']
    assert all(events[i - 1] == 'idle' for i in ticks)   # inputs taken before each tick


def test_an_exception_in_tick_stops_the_loop_and_is_kept_for_the_owner() -> None:
    def tick(k: int) -> bool:
        raise RuntimeError('model blew up')

    loop = PeriodicLoop(1e-3, tick).start()
    loop.join(5.0)
    assert not loop.running
    assert isinstance(loop.error, RuntimeError) and 'blew up' in str(loop.error)


def test_a_non_positive_period_is_refused() -> None:
    with pytest.raises(ValueError, match='period'):
        PeriodicLoop(0.0, lambda k: False)


def test_timing_summary_percentiles_and_window_on_known_samples() -> None:
    stats = TimingStats()
    for i in range(1, 101):                 # periods 1..100 ms, lateness 0.01..1 ms
        stats.add(i * 1e-3, i * 1e-5)
    s = stats.summary(50e-3)
    assert s['period_p50'] == pytest.approx(50e-3, abs=1.5e-3)   # nearest rank
    assert s['period_p99'] == pytest.approx(99e-3, abs=1e-3)
    assert s['period_max'] == pytest.approx(100e-3)
    assert s['period_mean'] == pytest.approx(50.5e-3)
    assert s['period_error_p99'] == pytest.approx(49e-3, abs=1e-3)   # |100 - 50| is the max
    w = stats.summary(50e-3, last=10)        # only periods 91..100
    assert w['period_p50'] == pytest.approx(95e-3, abs=1e-3)
    assert w['lateness_p99'] == pytest.approx(1e-3, abs=1e-5)


def test_timing_ring_buffer_drops_the_oldest_tenth_when_full() -> None:
    stats = TimingStats(capacity=100)
    for i in range(150):
        stats.add(float(i), 0.0)
    assert len(stats.periods) <= 100 and stats.periods[-1] == 149.0
    assert stats.periods[0] > 0.0


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='PR_SET_TIMERSLACK is Linux')
def test_the_loop_thread_runs_with_a_1_us_timer_slack() -> None:
    import ctypes
    libc = ctypes.CDLL(None, use_errno=True)
    seen: list[int] = []
    before = libc.prctl(30, 0, 0, 0, 0)             # PR_GET_TIMERSLACK of the calling thread

    def tick(k: int) -> bool:
        seen.append(libc.prctl(30, 0, 0, 0, 0))
        return False

    run_loop(PeriodicLoop(1e-3, tick))
    assert seen == [TIMER_SLACK_NS]
    assert libc.prctl(30, 0, 0, 0, 0) == before     # per thread: the caller keeps its own


def test_input_watchdog_counts_from_the_loops_first_request_not_from_an_old_answer() -> None:
    """The start-up answer arrived 5 s before the loop's first tick: not stale then; stale only
    once ``timeout_s`` passed after the first request without a newer answer."""
    w = InputWatchdog(0.02)
    assert not w.stale(100.0, 95.0)              # first tick, the answer is 5 s old
    assert not w.stale(100.015, 95.0)            # 15 ms after the first request
    assert w.stale(100.021, 95.0)                # 21 ms: stale
    assert not w.stale(100.030, 100.025)         # a fresh answer
    assert w.stale(100.046, 100.025)             # 21 ms after it

