#!/usr/bin/env python3
"""Realtime-mode loop timing of sim_node over DDS on loopback (catenary and damper as processes).

Runs sim_node in ``mode:=realtime`` for ``--duration`` seconds of wall time (default 60) with
catenary_node and damper_node, then reports from sim_node's timing log: achieved rate, period
p50/p99/max, p99 period error, overruns, skipped deadlines, and the sim -> damper -> sim round
trip p50/p99. Goals here: mean period 1.000 ms, p99 period error <= 0.3 ms, round trip p99 <= 1 ms.
Every DDS participant uses the project's loopback-only configuration.

It also reports the share of CPU time the hypervisor stole from this VM during the run
(``cpu_steal_pct``, from /proc/stat): on a shared host the tail latencies follow it, so a
figure is only comparable with another at a similar steal.
Prints one JSON object on its last line.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _host import StealMeter  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, '..')


def pct(v, q):
    v = sorted(v)
    return v[min(len(v) - 1, int(round(q / 100 * (len(v) - 1))))] if v else float('nan')


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=60.0)
    ap.add_argument('--rt-priority', type=int, default=0,
                    help='SCHED_FIFO priority of the node processes (PANTO_RT_PRIORITY); 0 = normal')
    args = ap.parse_args()
    env = dict(os.environ, PANTO_BACKEND='dds', PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''),
               PANTO_RT_PRIORITY=str(args.rt_priority))
    log = os.path.join(tempfile.mkdtemp(prefix='panto_timing_'), 'timing.json')
    node = lambda m, *p: [sys.executable, '-m', m, '--ros-args'] + [x for kv in p for x in ('-p', kv)]  # noqa: E731
    peers = [subprocess.Popen(node('panto_ros.nodes.catenary_node'), env=env),
             subprocess.Popen(node('panto_ros.nodes.damper_node'), env=env)]
    steal = StealMeter().start()
    try:
        res = subprocess.run(node('panto_ros.nodes.sim_node', 'mode:=realtime', f'duration:={args.duration}',
                                  f'timing_log:={log}', 'realtime_timeout_s:=0.5'),
                             env=env, timeout=args.duration + 120)
    finally:
        steal.stop()
        for p in peers:
            p.send_signal(signal.SIGINT)
            p.wait(20)
    with open(log, encoding='utf-8') as fh:
        data = json.load(fh)
    per, rtt = data['periods'], data['rtt']
    mean = sum(per) / len(per)
    out = {
        'benchmark': 'loop_timing', 'duration_s': args.duration, 'rt_priority': args.rt_priority,
        'sim_node_exit': res.returncode,
        'ticks': data['summary']['ticks'], 'achieved_rate_hz': 1.0 / mean,
        'period_mean_ms': mean * 1e3, 'period_p50_ms': pct(per, 50) * 1e3, 'period_p99_ms': pct(per, 99) * 1e3,
        'period_max_ms': max(per) * 1e3, 'period_error_p99_ms': pct([abs(p - 1e-3) for p in per], 99) * 1e3,
        'overruns': data['summary']['overruns'], 'skipped': data['summary']['skipped'],
        'rtt_p50_ms': pct(rtt, 50) * 1e3, 'rtt_p99_ms': pct(rtt, 99) * 1e3, 'rtt_samples': len(rtt),
        'cpu_steal_pct': steal.pct,
        'goals': {'period_mean_ms': 1.0, 'period_error_p99_ms': 0.3, 'rtt_p99_ms': 1.0},
    }
    print(json.dumps(out))


if __name__ == '__main__':
    main()
