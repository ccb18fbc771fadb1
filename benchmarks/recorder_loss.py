#!/usr/bin/env python3
"""kill -9 of recorder_node at random times: how much is lost, and does every bag recover?

Each run starts recorder_node (DDS backend, loopback-only, its own domain), publishes sim
steps at 1 kHz wall time from this process on five of the graph's 1 kHz topics (damper
kinematics and force, contact force, head state, /clock; one message each per step), kills the
recorder with SIGKILL at a random time, then runs ``panto bag recover`` and opens the result in
``mcap``'s indexed reader (summary + every message) and in rosbags' ``Reader``.

Loss of a run = wall time between the kill and the publication of the newest step that every
topic of the recovered bag holds, with every step before it present (the steps are checked
contiguous: a hole counts as loss from the hole on).  Goal (issue 13): largest loss <= 1 s,
every bag opens indexed after recovery.

By default the publisher honours the recorder's back-pressure as sim_node does in lockstep
(:class:`panto_ros.nodes.recorder_link.RecorderLink`: no step more than 500 steps ahead of what
the recorder reports written); ``--no-backpressure`` publishes blindly at 1 kHz (realtime mode).

Prints one JSON object on its last line: runs, kill times, losses [s] per run, largest and
median loss, lost steps, recovered (all bags indexed after recover), the goals met.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, '..')
sys.path[:0] = [ROOT]

from panto_ros.middleware import loopback  # noqa: E402

GOAL_LOSS_S = 1.0


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop(loopback.ALLOW_NETWORK_ENV, None)
    env['CYCLONEDDS_URI'] = loopback.loopback_config_xml()
    env['PANTO_BACKEND'] = 'dds'
    env['PYTHONPATH'] = ROOT + (os.pathsep + env['PYTHONPATH'] if env.get('PYTHONPATH') else '')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def one_run(tmp: str, kill_after_s: float, backpressure: bool) -> dict:
    """One recording killed ``kill_after_s`` after the first step; returns its figures."""
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from panto_ros.analysis.bagtools import recover_bag
    from panto_ros.middleware import create_node, set_stamp, topics
    from panto_ros.nodes.recorder_link import RecorderLink

    bag, ready = os.path.join(tmp, 'bag'), os.path.join(tmp, 'ready')
    rec = subprocess.Popen([sys.executable, '-m', 'panto_ros.nodes.recorder_node', '--ros-args',
                            '-p', f'bag_path:={bag}', '-p', f'ready_file:={ready}'],
                           env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    specs = (topics.DAMPER_KINEMATICS, topics.DAMPER_FORCE, topics.CONTACT_FORCE,
             topics.HEAD_STATE, topics.CLOCK)
    node = create_node('recorder_loss_publisher', args=[], install_signal_handlers=False)
    sent: list[float] = []
    try:
        t_end = time.monotonic() + 60.0
        while not os.path.exists(ready):
            if time.monotonic() > t_end or rec.poll() is not None:
                raise RuntimeError('recorder did not start')
            time.sleep(0.02)
        pubs = {s.name: node.create_publisher(s.type, s.name, qos=s.qos) for s in specs}
        link = RecorderLink(node, 1) if backpressure else None
        for pub in pubs.values():
            node.wait_for_subscribers(pub, 1, timeout_s=20.0, settle_s=0.0)
        if link is not None:
            node.wait_for(lambda: link.seen, 5.0)
        node.wait_for(lambda: False, 0.3)
        JS, WS, Clock = (node.msg_type(s.type) for s in
                         (topics.DAMPER_KINEMATICS, topics.DAMPER_FORCE, topics.CLOCK))
        t0 = time.monotonic()
        k, killed = 0, math.nan
        while True:
            now = time.monotonic() - t0
            if math.isnan(killed) and now >= kill_after_s:
                rec.send_signal(signal.SIGKILL)
                killed = now
            if now >= kill_after_s + 0.2:
                break
            while k < int(now * 1000.0) + 1:
                if link is not None and math.isnan(killed):
                    link.wait_caught_up(node, (k + 1) * 1_000_000, 1e-3)
                k += 1
                stamp = k * 1_000_000
                for s in (topics.DAMPER_KINEMATICS, topics.HEAD_STATE):
                    m = JS()
                    m.name, m.position, m.velocity = ['x'], [k * 1e-6], [0.0]
                    set_stamp(m.header.stamp, stamp)
                    pubs[s.name].publish(m)
                for s in (topics.DAMPER_FORCE, topics.CONTACT_FORCE):
                    f = WS()
                    set_stamp(f.header.stamp, stamp)
                    f.wrench.force.z = float(k)
                    pubs[s.name].publish(f)
                c = Clock()
                set_stamp(c.clock, stamp)
                pubs[topics.CLOCK.name].publish(c)
                sent.append(time.monotonic() - t0)
                if link is not None:
                    node.spin_once(0.0)
            time.sleep(0.0005)
        rec.wait(10.0)
    finally:
        node.shutdown()
        if rec.poll() is None:
            rec.kill()
            rec.wait()
    result = {'kill_after_s': round(kill_after_s, 3), 'published_steps': len(sent)}
    try:
        rep = recover_bag(bag)
        result['recovered_messages'] = rep['messages']
    except Exception as err:  # noqa: BLE001 - reported, counts as not recovered
        result.update(recovered=False, error=f'{type(err).__name__}: {err}', loss_s=killed)
        return result
    store = get_typestore(Stores.ROS2_JAZZY)
    per_topic: dict[str, list[int]] = {}
    ok = True
    try:
        files = [f for f in os.listdir(bag) if f.endswith('.mcap')]
        with open(os.path.join(bag, files[0]), 'rb') as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            n = sum(1 for _ in reader.iter_messages())
            ok = summary is not None and n == summary.statistics.message_count
        with Reader(bag) as r:
            for conn, _t, raw in r.messages():
                if conn.topic in {s.name for s in specs}:
                    msg = store.deserialize_cdr(raw, conn.msgtype)
                    st = msg.clock if conn.topic == '/clock' else msg.header.stamp
                    per_topic.setdefault(conn.topic, []).append(
                        (st.sec * 10**9 + st.nanosec) // 1_000_000)
        ok = ok and os.path.isfile(os.path.join(bag, 'metadata.yaml'))
    except Exception as err:  # noqa: BLE001
        ok = False
        result['error'] = f'{type(err).__name__}: {err}'
    contiguous = []
    for s in specs:
        steps = per_topic.get(s.name, [])
        last = 0
        for i, v in enumerate(steps, start=1):
            if v != i:
                break
            last = i
        contiguous.append(last)
    k_last = min(contiguous) if contiguous else 0
    t_kept = sent[k_last - 1] if k_last > 0 else 0.0
    steps_at_kill = sum(1 for w in sent if w <= killed)
    result.update(recovered=bool(ok), steps_kept=k_last, steps_at_kill=steps_at_kill,
                  lost_steps=max(0, steps_at_kill - k_last), loss_s=round(killed - t_kept, 4))
    return result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=10)
    ap.add_argument('--seed', type=int, default=13)
    ap.add_argument('--min-s', type=float, default=0.5, help='earliest kill after the first step [s]')
    ap.add_argument('--max-s', type=float, default=4.0, help='latest kill after the first step [s]')
    ap.add_argument('--no-backpressure', action='store_true',
                    help='publish blindly at 1 kHz (realtime mode) instead of as lockstep does')
    args = ap.parse_args()
    os.environ.pop(loopback.ALLOW_NETWORK_ENV, None)
    os.environ['PANTO_BACKEND'] = 'dds'
    os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
    loopback.apply_loopback_config()
    rng = random.Random(args.seed)
    runs = []
    for i in range(args.runs):
        with tempfile.TemporaryDirectory(prefix='recorder_loss_') as tmp:
            r = one_run(tmp, rng.uniform(args.min_s, args.max_s), not args.no_backpressure)
        print(json.dumps(r), flush=True)
        runs.append(r)
    losses = [r['loss_s'] for r in runs]
    out = {
        'runs': len(runs), 'backpressure': not args.no_backpressure, 'seed': args.seed,
        'kill_after_s': [r['kill_after_s'] for r in runs],
        'loss_s': losses, 'largest_loss_s': max(losses), 'median_loss_s': statistics.median(losses),
        'lost_steps': [r.get('lost_steps') for r in runs],
        'recovered_all_indexed': all(r.get('recovered') for r in runs),
        'goal_largest_loss_s': GOAL_LOSS_S,
        'goals_met': max(losses) <= GOAL_LOSS_S and all(r.get('recovered') for r in runs),
    }
    print(json.dumps(out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
