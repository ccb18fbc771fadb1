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

``--secure [KEYSTORE]`` (a sourced ROS 2: rclpy backend) also measures the DDS leg of the HIL
loop, plain and with DDS Security in the same run: a simulator process (enclave
``/panto/sim_node``) sends ``/panto/damper/kinematics`` and waits for the bridge process
(enclave ``/panto/damper_bridge_node``) to answer on ``/panto/damper/force`` with the same stamp
(ping-pong, as lockstep), ``--dds-duration`` seconds per run, ``--repeat`` runs of each,
alternating; reported as ``dds_round_trip`` p50/p99 [ms] per run and their ratio secure/plain.
Without KEYSTORE a throwaway one is made (``panto_ros.security``). Every process runs on the
CPUs this script was given (``taskset``).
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


def _dds_node(name: str, enclave: bool):
    from panto_ros.middleware import create_node
    args = ['--ros-args', '--enclave', f'/panto/{name}'] if enclave else []
    return create_node(name, args=args, backend='rclpy', install_signal_handlers=False)


def dds_echo(seconds: float, enclave: bool) -> None:
    """Child: the bridge's DDS side -- answer each kinematics sample with a force of its stamp."""
    from panto_ros.middleware import topics
    from panto_ros.nodes.common import header_ns, wrench_z
    node = _dds_node('damper_bridge_node', enclave)
    W = node.msg_type(topics.DAMPER_FORCE.type)
    pub = node.create_publisher(topics.DAMPER_FORCE.type, topics.DAMPER_FORCE.name,
                                qos=topics.DAMPER_FORCE.qos)
    node.create_subscription(topics.DAMPER_KINEMATICS.type, topics.DAMPER_KINEMATICS.name,
                             lambda m: pub.publish(wrench_z(W, header_ns(m), 0.0)),
                             qos=topics.DAMPER_KINEMATICS.qos)
    print('ready', flush=True)
    node.wait_for(lambda: False, seconds)
    node.shutdown()


def dds_ping(seconds: float, enclave: bool) -> None:
    """Child: the simulator's DDS side -- send, wait for the answer, time it; print JSON."""
    from panto_ros.middleware import topics
    from panto_ros.nodes.common import header_ns, joint_state
    node = _dds_node('sim_node', enclave)
    J = node.msg_type(topics.DAMPER_KINEMATICS.type)
    pub = node.create_publisher(topics.DAMPER_KINEMATICS.type, topics.DAMPER_KINEMATICS.name,
                                qos=topics.DAMPER_KINEMATICS.qos)
    got: dict[int, float] = {}
    node.create_subscription(topics.DAMPER_FORCE.type, topics.DAMPER_FORCE.name,
                             lambda m: got.setdefault(header_ns(m), time.perf_counter()),
                             qos=topics.DAMPER_FORCE.qos)
    node.wait_for(lambda: pub.matched_count() > 0, 30.0)
    rtt, lost = [], 0
    t_end = time.perf_counter() + 1.0 + seconds          # 1 s warm-up (handshakes, first samples)
    while time.perf_counter() < t_end:
        stamp = time.time_ns()
        t0 = time.perf_counter()
        pub.publish(joint_state(J, stamp, ['s', 'x'], [1.0, 0.0], [0.0, 0.0]))
        if node.wait_for(lambda: stamp in got, 0.1):
            if time.perf_counter() > t_end - seconds:
                rtt.append(got[stamp] - t0)
        else:
            lost += 1
        time.sleep(0.001)
    node.shutdown()
    print(json.dumps({'n': len(rtt), 'lost': lost, 'p50_ms': pct(rtt, 50) * 1e3,
                      'p99_ms': pct(rtt, 99) * 1e3}), flush=True)


def dds_round_trips(keystore: str, seconds: float, repeat: int) -> dict:
    """Plain and secured ping-pong runs, alternating, each a fresh pair of processes."""
    import subprocess
    import tempfile
    from panto_ros import security
    from panto_ros.middleware import loopback
    tmp = None
    if not keystore:
        tmp = tempfile.TemporaryDirectory(prefix='panto_hil_latency_ks_')
        keystore = str(security.create_keystore(os.path.join(tmp.name, 'keystore')))
    for name in ('/panto/sim_node', '/panto/damper_bridge_node'):
        security.check_enclave(keystore, name)
    base = dict(os.environ, PANTO_BACKEND='rclpy', PYTHONUNBUFFERED='1',
                CYCLONEDDS_URI=loopback.loopback_config_xml(),
                ROS_DOMAIN_ID=str(150 + os.getpid() % 50),
                PYTHONPATH=os.pathsep.join([os.path.join(os.path.dirname(__file__), '..'),
                                            os.environ.get('PYTHONPATH', '')]))
    for k in security.SECURITY_ENV:
        base.pop(k, None)
    runs: dict[str, list] = {'plain': [], 'secure': []}
    me = os.path.abspath(__file__)
    try:
        for _ in range(repeat):
            for mode in ('plain', 'secure'):
                env = dict(base, **(security.ros_security_env(keystore) if mode == 'secure' else {}))
                flag = ['--enclave'] if mode == 'secure' else []
                echo = subprocess.Popen([sys.executable, me, '--dds-echo', str(seconds + 40), *flag],
                                        env=env, stdout=subprocess.PIPE, text=True)
                try:
                    assert echo.stdout.readline().strip() == 'ready'
                    ping = subprocess.run([sys.executable, me, '--dds-ping', str(seconds), *flag],
                                          env=env, capture_output=True, text=True,
                                          timeout=seconds + 60)
                    runs[mode].append(json.loads(ping.stdout.strip().splitlines()[-1]))
                finally:
                    echo.terminate()
                    echo.wait(10)
    finally:
        if tmp is not None:
            tmp.cleanup()
    med = {m: sorted(r['p50_ms'] for r in v)[len(v) // 2] for m, v in runs.items()}
    return {'runs': runs, 'seconds_per_run': seconds,
            'p50_ms_median': med, 'ratio_p50_secure_plain': med['secure'] / med['plain'],
            'ratio_p99_secure_plain_per_pair': [s['p99_ms'] / p['p99_ms'] for p, s in
                                                zip(runs['plain'], runs['secure'])]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=60.0)
    ap.add_argument('--delay', type=float, default=0.003, help='emulated transport delay [s]')
    ap.add_argument('--interface', default='virtual')
    ap.add_argument('--channel', default='panto_hil_latency')
    ap.add_argument('--secure', nargs='?', const='', default=None, metavar='KEYSTORE',
                    help='also the DDS leg, plain and secured (rclpy; default: a throwaway keystore)')
    ap.add_argument('--dds-duration', type=float, default=10.0, help='[s] per DDS run')
    ap.add_argument('--repeat', type=int, default=3, help='DDS runs of each mode')
    ap.add_argument('--dds-echo', type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument('--dds-ping', type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument('--enclave', action='store_true', help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.dds_echo is not None:
        return dds_echo(args.dds_echo, args.enclave)
    if args.dds_ping is not None:
        return dds_ping(args.dds_ping, args.enclave)
    dds = None
    if args.secure is not None:
        import importlib.util
        if importlib.util.find_spec('rclpy') is None:
            sys.exit('hil_latency.py --secure: needs a sourced ROS 2 (rclpy): DDS Security runs on '
                     'the rclpy backend only')
        dds = dds_round_trips(args.secure, args.dds_duration, args.repeat)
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
    if dds is not None:
        out['dds_round_trip'] = dds
    print(json.dumps(out, default=str))


if __name__ == '__main__':
    main()
