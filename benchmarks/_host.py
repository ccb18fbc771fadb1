"""Host figures the timing benchmarks report beside their own: CPU time stolen by the hypervisor.

On a shared VM the tail latencies of a 1 kHz loop follow the steal (time the vCPUs wanted to run
and the host ran something else), so a timing figure is only comparable with another measured
at a similar steal.
"""
from __future__ import annotations


class StealMeter:
    """Share of CPU time stolen between :meth:`start` and :meth:`stop` [%] (Linux /proc/stat)."""

    def __init__(self) -> None:
        self._before: list[int] | None = None
        self.pct: float | None = None

    def start(self) -> 'StealMeter':
        self._before = cpu_times()
        return self

    def stop(self) -> float | None:
        self.pct = steal_pct(self._before, cpu_times())
        return self.pct


def cpu_times() -> list[int] | None:
    """Aggregate CPU jiffies from /proc/stat (user nice system idle iowait irq softirq steal)."""
    try:
        with open('/proc/stat', encoding='ascii') as fh:
            fields = fh.readline().split()
    except OSError:
        return None
    return [int(v) for v in fields[1:9]] if fields and fields[0] == 'cpu' else None


def steal_pct(before: list[int] | None, after: list[int] | None) -> float | None:
    if before is None or after is None:
        return None
    delta = [b - a for a, b in zip(before, after)]
    total = sum(delta)
    return 100.0 * delta[7] / total if total > 0 else None
