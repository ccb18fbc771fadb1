#!/usr/bin/env python3
"""Realtime-mode loop timing of sim_node on loopback (catenary and damper as processes).

``--backend dds`` (default): the Cyclone DDS backend (no ROS 2 needed). ``--backend rclpy``: the
same three nodes on rclpy (rmw_cyclonedds_cpp) -- run it in a sourced ROS 2 environment with a
python that imports rclpy (``. "$(bash ../shared/ros2/ensure.sh | tail -1)"`` then
``python3 benchmarks/loop_timing.py --backend rclpy``).

Runs sim_node in ``mode:=realtime`` for ``--duration`` seconds of wall time (default 60) with
catenary_node and damper_node, then reports from sim_node's timing log: achieved rate, period
p50/p99/max, p99 period error, overruns, skipped deadlines, and the sim -> damper -> sim round
trip p50/p99. Goals here: mean period 1.000 ms, p99 period error <= 0.3 ms, round trip p99 <= 1 ms.
Every DDS participant uses the project's loopback-only configuration.

By default the nodes run in the realtime deployment of ``panto launch --rt-priority 30 --cpus 0/1``
(:func:`panto_ros.launcher.realtime_env`: sim_node SCHED_FIFO 30 alone on CPU 0, damper_node 20
and catenary_node normal on CPU 1: :func:`default_cpus`; ``--cpus 0`` puts all on CPU 0); ``--rt-priority 0 --cpus ''`` runs them on the plain scheduler. The JSON
says what the host applied (``sim_policy``, ``sim_cpus``): an unprivileged run falls back to the
normal scheduler with a warning.

It also reports the share of CPU time the hypervisor stole from this VM during the run
(``cpu_steal_pct``, from /proc/stat) and the periods longer than 10 ms (``stalls_over_10ms``:
here ~22 ms each, when the host deschedules the vCPU): on a shared host the tail latencies
follow them, so a figure is only comparable with another at a similar steal.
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
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, '..')
sys.path[:0] = [HERE, ROOT]
from _host import StealMeter  # noqa: E402
from panto_ros.launcher import realtime_env, view_cpus  # noqa: E402


#: The issue's goals: mean period 1.000 ms (to three decimals), p99 |period - 1 ms| and round trip p99.
GOALS = {'period_mean_ms': 1.0, 'period_error_p99_ms': 0.3, 'rtt_p99_ms': 1.0}


def pct(v, q):
    v = sorted(v)
    return v[min(len(v) - 1, int(round(q / 100 * (len(v) - 1))))] if v else float('nan')


def _scheduling_of(pid: int, after_s: float) -> dict[str, object]:
    """The scheduling policy and CPUs sim_node's process actually got, read ``after_s`` after its
    start (it applies them only once its imports are done: 1 s was too early on a loaded host)."""
    time.sleep(after_s)
    try:
        policy = os.sched_getscheduler(pid)
        names = {os.SCHED_OTHER: 'SCHED_OTHER', os.SCHED_FIFO: 'SCHED_FIFO'}
        return {'sim_policy': names.get(policy, str(policy)), 'sim_cpus': sorted(os.sched_getaffinity(pid))}
    except OSError:
        return {'sim_policy': None, 'sim_cpus': None}


def default_cpus(backend: str, n_cpus: int) -> str:
    """The placement measured best on this 2-vCPU VM (README, "Realtime on rclpy"): sim_node alone
    on CPU 0, its peers on CPU 1 (``'0/1'``), for both backends.  The rclpy graph needs
    ~0.94 cpu-s/s, the RT budget of one CPU (round trip p99 1.3-12 ms on one CPU against
    0.52-1.30 ms split).  The DDS graph fits one CPU (its default until session 6: at high
    steal, waking the other vCPU cost more), but in session 6 (steal 0.04-0.15 %) split it
    held a round trip p99 of 0.40-0.48 ms in 4 of 4 runs, against 0.44-2.24 ms (above 1 ms
    in 4 of 8) on ``'0'`` in the same hour.  ``backend``
    is kept for a placement that differs again.  One CPU only: ``'0'``."""
    del backend
    return '0/1' if n_cpus >= 2 else '0'


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=60.0)
    ap.add_argument('--backend', choices=('dds', 'rclpy'), default='dds',
                    help='middleware backend of all three nodes (rclpy: needs a sourced ROS 2)')
    ap.add_argument('--peer-backend', choices=('dds', 'rclpy'), default=None,
                    help="backend of catenary_node and damper_node (default: --backend's); a mixed graph "
                         'tells which side of the round trip costs what')
    ap.add_argument('--rt-priority', type=int, default=30,
                    help="sim_node's SCHED_FIFO priority P (damper P-10, catenary normal); 0 = off")
    ap.add_argument('--cpus', default=None, help="CPUs of every node process (cpu-list), or LOOP/OTHERS "
                    "('0/1': sim_node on 0, catenary and damper on 1); '' = all. Default: the "
                    "realtime deployment of the backend (default_cpus)")
    ap.add_argument('-p', '--sim-param', action='append', default=[], metavar='NAME:=VALUE',
                    help='extra sim_node parameter (repeatable), e.g. spin_s:=0.0')
    ap.add_argument('--view', action='store_true',
                    help='two runs in one window: without, then with panto view and two clients')
    ap.add_argument('--with-view', action='store_true', help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.cpus is None:
        args.cpus = default_cpus(args.backend, os.cpu_count() or 1)
    if args.view:   # the same measurement without and with the live view, one after the other
        argv = [a for a in sys.argv[1:] if a != '--view']
        runs = {}
        for key, extra in (('without_view', []), ('with_view', ['--with-view'])):
            with tempfile.TemporaryFile('w+') as out:   # a file, not a pipe an orphan could hold
                subprocess.run([sys.executable, __file__, *argv, *extra], check=True, stdout=out)
                out.seek(0)
                runs[key] = json.loads(out.read().splitlines()[-1])
        print(json.dumps({'benchmark': 'loop_timing --view', **runs}))
        return
    if args.backend == 'rclpy':
        import importlib.util
        if importlib.util.find_spec('rclpy') is None:
            sys.exit(f'loop_timing: --backend rclpy needs rclpy importable by {sys.executable} '
                     '(source a ROS 2 environment first)')
    env = dict(os.environ, PANTO_BACKEND=args.backend,
               PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    for var in ('PANTO_RT_PRIORITY', 'PANTO_CPUS'):
        env.pop(var, None)
    peer_backend = args.peer_backend or args.backend
    role_env = lambda role: dict(env, **realtime_env(role, args.rt_priority, args.cpus),  # noqa: E731
                                 **({} if role == 'sim_node' else {'PANTO_BACKEND': peer_backend}))
    log = os.path.join(tempfile.mkdtemp(prefix='panto_timing_'), 'timing.json')
    node = lambda m, *p: [sys.executable, '-m', m, '--ros-args'] + [x for kv in p for x in ('-p', kv)]  # noqa: E731
    peers = [subprocess.Popen(node('panto_ros.nodes.catenary_node'), env=role_env('catenary_node')),
             subprocess.Popen(node('panto_ros.nodes.damper_node'), env=role_env('damper_node'))]
    viewer = None
    if args.with_view:  # panto view (the launcher's role env) with a Foxglove and a page client
        from _view_load import ViewLoad
        viewer = ViewLoad(dict(env, **realtime_env('view', args.rt_priority, view_cpus(args.cpus))))
        peers.append(viewer)
    steal = StealMeter().start()
    load_start = os.getloadavg()[0]
    sim = subprocess.Popen(node('panto_ros.nodes.sim_node', 'mode:=realtime', f'duration:={args.duration}',
                                f'timing_log:={log}', 'realtime_timeout_s:=0.5', *args.sim_param),
                           env=role_env('sim_node'))
    try:
        applied = _scheduling_of(sim.pid, min(5.0, 0.5 * args.duration))
        code = sim.wait(args.duration + 120)
    finally:
        steal.stop()
        if sim.poll() is None:
            sim.kill()
        for p in peers:
            p.send_signal(signal.SIGINT)
            p.wait(20)

    if not os.path.exists(log):
        sys.exit(f'loop_timing: sim_node exited with {code} and wrote no timing log (see its messages above)')
    with open(log, encoding='utf-8') as fh:
        data = json.load(fh)
    per, rtt = data['periods'], data['rtt']
    mean = sum(per) / len(per)
    out = {
        'benchmark': 'loop_timing', 'backend': args.backend, 'peer_backend': peer_backend, 'duration_s': args.duration,
        'rt_priority': args.rt_priority,
        'cpus': args.cpus, **applied, 'sim_node_exit': code,
        'ticks': data['summary']['ticks'], 'achieved_rate_hz': 1.0 / mean,
        'period_mean_ms': mean * 1e3, 'period_p50_ms': pct(per, 50) * 1e3, 'period_p99_ms': pct(per, 99) * 1e3,
        'period_max_ms': max(per) * 1e3, 'period_error_p99_ms': pct([abs(p - 1e-3) for p in per], 99) * 1e3,
        'overruns': data['summary']['overruns'], 'skipped': data['summary']['skipped'],
        'rtt_p50_ms': pct(rtt, 50) * 1e3, 'rtt_p99_ms': pct(rtt, 99) * 1e3, 'rtt_samples': len(rtt),
        'stalls_over_10ms': sum(1 for p in per if p > 10e-3),
        'cpu_steal_pct': steal.pct,
        **({'view': viewer.summary()} if viewer else {}),
        'load_avg_1m_start_end': [load_start, os.getloadavg()[0]],
        'goals': GOALS,
    }
    out['goals_met'] = {'period_mean_ms': round(out['period_mean_ms'], 3) == GOALS['period_mean_ms'],
                        'period_error_p99_ms': out['period_error_p99_ms'] <= GOALS['period_error_p99_ms'],
                        'rtt_p99_ms': out['rtt_p99_ms'] <= GOALS['rtt_p99_ms']}
    print(json.dumps(out))


if __name__ == '__main__':
    main()
