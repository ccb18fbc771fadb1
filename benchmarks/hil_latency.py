#!/usr/bin/env python3
"""Command -> force latency of the bench loop in real time: bridge and emulator on a CAN bus.

The bridge runs its 1 kHz loop (absolute deadlines) commanding a 2 Hz, 20 mm stroke sinusoid;
the bench emulator runs its own real-time loop in another thread, as a bench would (3 ms
transport delay by default, 80 Hz actuator). Reported over ``--duration`` seconds (default 60):

* ``link_latency`` -- command frame sent -> feedback frame echoing its alive counter received
  (communication and cycle alignment only), p50/p99 [ms];
* ``loop_delay`` -- the bridge's online estimate (cross-correlation of commanded and measured
  stroke: transport delay + actuator lag + cycle), p50/p99 [ms];
* missed cycles: bridge loop overruns and skipped deadlines, emulator overruns, bridge faults.

python-can ``virtual`` bus by default; ``--interface socketcan --channel vcan0`` on a host with
vcan. Also reports the CPU time stolen by the hypervisor during the run (``cpu_steal_pct``).
Prints one JSON object on its last line.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import threading
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _host import StealMeter  # noqa: E402

from panto_ros.bench.bridge import BenchBridge, BridgeState  # noqa: E402
from panto_ros.bench.emulator import BenchEmulator  # noqa: E402
from panto_ros.sim.realtime import PeriodicLoop  # noqa: E402


def pct(v, q):
    v = sorted(x for x in v if math.isfinite(x))
    return v[min(len(v) - 1, int(round(q / 100 * (len(v) - 1))))] if v else math.nan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=60.0)
    ap.add_argument('--delay', type=float, default=0.003, help='emulated transport delay [s]')
    ap.add_argument('--interface', default='virtual')
    ap.add_argument('--channel', default='panto_hil_latency')
    args = ap.parse_args()
    can_cfg = {'interface': args.interface, 'channel': args.channel}
    emu = BenchEmulator({'can': can_cfg, 'actuator': {'transport_delay_s': args.delay}})
    bridge = BenchBridge({'can': can_cfg})
    stop = threading.Event()
    emu_thread = threading.Thread(target=lambda: setattr(emu, '_bench_stats', emu.run(stop)), daemon=True)
    emu_thread.start()
    t0 = time.perf_counter()
    link, delay, faults = [], [], []
    state = {'active_at': None}

    def tick(k: int) -> bool:
        t = time.perf_counter() - t0
        if bridge.state is BridgeState.INACTIVE and not bridge.faults and t > 0.1:
            try:
                bridge.activate(t)
                state['active_at'] = t
            except Exception:
                pass
        x = 0.02 * math.sin(2 * math.pi * 2.0 * t)
        v = 0.02 * 2 * math.pi * 2.0 * math.cos(2 * math.pi * 2.0 * t)
        bridge.update(t, x, v)
        if k % 10 == 0 and bridge.state is BridgeState.ACTIVE:
            st = bridge.status()
            link.append(st['link_latency_s'])
            if st['delay_valid']:
                delay.append(st['delay_s'])
        if bridge.faults and not faults:
            faults.append(bridge.status()['fault_detail'])
        return time.perf_counter() - t0 < args.duration
    steal = StealMeter().start()
    loop = PeriodicLoop(1e-3, tick, name='bridge-1kHz').start()
    loop.join(args.duration + 30)
    steal.stop()
    stop.set()
    emu_thread.join(5)
    bridge.deactivate()
    bridge.close()
    emu.close()
    s = loop.stats.summary(1e-3)
    es = getattr(emu, '_bench_stats', None)
    out = {
        'benchmark': 'hil_latency', 'duration_s': args.duration, 'interface': args.interface,
        'emulated_transport_delay_ms': args.delay * 1e3,
        'link_latency_p50_ms': pct(link, 50) * 1e3, 'link_latency_p99_ms': pct(link, 99) * 1e3,
        'loop_delay_p50_ms': pct(delay, 50) * 1e3, 'loop_delay_p99_ms': pct(delay, 99) * 1e3,
        'bridge_cycles': s['ticks'], 'bridge_overruns': s['overruns'], 'bridge_skipped': s['skipped'],
        'bridge_period_p99_ms': s['period_p99'] * 1e3,
        'emulator_cycles': getattr(es, 'cycles', None), 'emulator_overruns': getattr(es, 'overruns', None),
        'bridge_faults': faults, 'cpu_steal_pct': steal.pct,
    }
    print(json.dumps(out, default=str))


if __name__ == '__main__':
    main()
