"""DDS Security on the HIL path against a REAL ROS 2 (rclpy, rmw_cyclonedds_cpp on Debian's
Cyclone DDS 0.10.2 and its security plugins) -- issue 14 item 1 and its tests.

The real damper_bridge_node (rclpy backend, its in-process emulated bench) runs as enclave
``/panto/damper_bridge_node`` of a throwaway keystore made by ``panto_ros.security``; the
legitimate simulator (a publisher of this process, enclave ``/panto/sim_node``) commands 0 mm.
While it does, three rogues each publish 30 mm for 2 s from their own processes:

* **no certificate** (security off in its environment);
* **a certificate without write permission**, twice: with the honest stack (its own access
  control refuses the writer) and with *forged* permissions -- a real identity from the
  keystore (the read-only ``/panto/rogue`` enclave) but a permissions document granting every
  topic, signed by the attacker's own CA, so its local check passes and only the bridge's side
  (remote permissions validation) stands between it and the bench.

Truths: the 30 mm target would show in the strokes the bridge commands and measures (its
``/panto/bench/status``), the bridge's own pairing counters (a rogue sample reaching it would be
rejected and latched as ``rogue_kinematics_writer``), the rogues' own matched counts, and which
shared objects the bridge process has mapped (``/proc/PID/maps``). Without security the same
rogue is caught by pairing: test_bench_node.py. Skipped where no ROS 2 is sourced.

**The legitimate HIL run is unaffected** (:func:`hil_comparison`): whole ``panto launch hil``
graphs in lockstep with the emulated bench stepped per request (``--bench-lockstep``: a run is
repeatable to the bit, the emulator's noise is seeded), the contact force read from each run's
bag. Two unsecured runs give the run-to-run spread; the secured run, while the same three
rogues join once it is RUNNING and publish 30 mm, must give the same contact force within that
spread; the control -- the no-certificate rogue against an unsecured graph -- must be latched
by pairing (the run ends in the safe state), which proves the rogue reaches an unprotected
bench and the comparison can fail.
"""
from __future__ import annotations

import os
import shutil
import sys
import time
from pathlib import Path

import pytest

from _ros2_helpers import Proc, needs_ros2, ros_env

pytestmark = needs_ros2

ROGUE_X = 0.030                  # [m] what the rogues command
ROGUE_S = 2.0                    # [s] how long each rogue publishes


def _forge(keystore: Path, attacker: Path) -> None:
    """The attacker's keystore: a stolen read-only identity, permissions signed by its own CA."""
    from panto_ros import security as sec
    real = sec.enclave_dir(keystore, '/panto/rogue')
    d = attacker / 'enclaves' / 'panto' / 'rogue'
    d.mkdir(parents=True)
    for f in ('cert.pem', 'key.pem', 'identity_ca.cert.pem'):
        shutil.copy(real / f, d / f)
    os.chmod(d / 'key.pem', 0o600)
    ca_key, ca_cert = sec._key_and_cert('attacker CA', ca=True)
    (d / 'permissions_ca.cert.pem').write_bytes(sec._cert_pem(ca_cert))
    gov = (keystore / 'enclaves' / 'governance.xml').read_bytes()
    (d / 'governance.p7s').write_bytes(sec._smime_sign(ca_cert, ca_key, gov))
    everything = sec.Role(('/*',), ('/*',), 'forged')
    from cryptography import x509
    cert = x509.load_pem_x509_certificate((d / 'cert.pem').read_bytes())
    perm = sec.permissions_xml('/panto/rogue', everything, *sec._cert_validity(cert)).encode()
    (d / 'permissions.xml').write_bytes(perm)
    (d / 'permissions.p7s').write_bytes(sec._smime_sign(ca_cert, ca_key, perm))


@pytest.fixture(scope='module')
def keystores(tmp_path_factory):
    pytest.importorskip('cryptography')
    from panto_ros import security
    root = tmp_path_factory.mktemp('sec')
    ks = security.create_keystore(root / 'keystore')
    security.create_enclave(ks, '/panto/rogue', role='view')
    # One process holds one enclave (Cyclone: one security configuration per domain and
    # process), so the test's simulator also reads the bench status: sim_node's writes, every read.
    sim = security.ROLES['sim_node']
    security.ROLES['test_sim'] = security.Role(sim.publish, ('/panto/*', '/clock'), 'test')
    try:
        security.create_enclave(ks, '/panto/sim_node', role='test_sim')
    finally:
        del security.ROLES['test_sim']
    _forge(ks, root / 'attacker')
    return ks, root / 'attacker'


@pytest.fixture
def secured_env(keystores):
    """This process's rclpy nodes secured (rcl reads the variables at each init)."""
    from panto_ros import security
    saved = {k: os.environ.get(k) for k in security.SECURITY_ENV}
    os.environ.update(security.ros_security_env(keystores[0]))
    yield keystores
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def _rogue(tmp_path: Path, name: str, env_extra: dict[str, str], enclave: str = '',
           env_of=None) -> Proc:
    env = (env_of or (lambda: ros_env('rclpy')))()
    for k in ('ROS_SECURITY_ENABLE', 'ROS_SECURITY_STRATEGY', 'ROS_SECURITY_KEYSTORE'):
        env.pop(k, None)
    env.update(env_extra)
    args = ['--ros-args', '--enclave', enclave] if enclave else []
    return Proc([sys.executable, str(Path(__file__).resolve().parent / '_rogue_publisher.py'),
                 str(ROGUE_S), str(ROGUE_X), *args], env, tmp_path, name)


def test_secured_bench_moves_only_on_its_simulator(tmp_path, secured_env) -> None:
    rogue_scenario(tmp_path, *secured_env, 'rclpy', lambda **extra: ros_env('rclpy', **extra))


def rogue_scenario(tmp_path: Path, keystore: Path, attacker: Path, backend: str, env_of) -> None:
    """The scenario of the module docstring on ``backend``; ``env_of(**extra)``: a child's
    environment on that backend (the test process's nodes use ``backend`` too)."""
    from panto_ros import security
    from test_bench_node import BRIDGE_ARGS, Monitor, Publisher
    sec_env = security.ros_security_env(keystore)
    child = lambda: env_of()                 # noqa: E731
    # a test of access control, not of timing: the rogues' start-up and handshakes load the
    # one CPU this test shares, so the bench's watchdogs get 0.5 s (the rule stays: any latched
    # fault fails the test)
    slack = [a for k in ('watchdog.cycle_overrun_s', 'watchdog.feedback_timeout_s',
                         'emulator.watchdog.command_timeout_s', 'target_timeout_s')
             for a in ('-p', f'{k}:=0.5')]
    bridge = Proc([sys.executable, *BRIDGE_ARGS, *slack, '-p', 'fault_exit_s:=1.0', '--enclave',
                   '/panto/damper_bridge_node'], env_of(**sec_env, PANTO_DDS_DISCOVERY_TRACE=str(
                       tmp_path / 'bridge_discovery.log')), tmp_path, 'bridge')
    legit = mon = None
    outputs: dict[str, str] = {}
    try:
        legit = Publisher('sim_node', 0.0, ('--ros-args', '--enclave', '/panto/sim_node'), backend)
        mon = Monitor(('--ros-args', '--enclave', '/panto/sim_node'), backend)
        legit.start()
        assert mon.wait(lambda: mon.last('state') == 'active', 60.0), (mon.status[-3:],
                                                                         bridge.output())
        maps = Path(f'/proc/{bridge.popen.pid}/maps').read_text()
        plugins = sorted({ln.split()[-1] for ln in maps.splitlines() if 'dds_security_' in ln})
        paired = mon.last('pairing.writer')
        t_before, acc_before = time.monotonic(), int(mon.last('pairing.accepted', '0'))
        n_before = len(mon.status)
        mon.wait(lambda: False, 1.0)
        rate_before = (int(mon.last('pairing.accepted')) - acc_before) / (time.monotonic()
                                                                          - t_before)
        rogues = {
            'no_certificate': lambda: _rogue(tmp_path, 'no_certificate', {}, '', child),
            'no_write_permission': lambda: _rogue(tmp_path, 'no_write_permission', sec_env,
                                                  '/panto/rogue', child),
            'forged_permissions': lambda: _rogue(tmp_path, 'forged_permissions', dict(
                sec_env, ROS_SECURITY_KEYSTORE=str(attacker)), '/panto/rogue', child),
        }
        t_rogue, acc_rogue = time.monotonic(), int(mon.last('pairing.accepted', '0'))
        codes = {}
        for name, start in rogues.items():         # one after the other
            proc = start()
            deadline = time.monotonic() + 60.0
            while proc.popen.poll() is None and time.monotonic() < deadline:
                mon.wait(lambda: False, 0.2)
            codes[name] = proc.wait(5.0)
            outputs[name] = proc.output()
        rate_rogue = (int(mon.last('pairing.accepted')) - acc_rogue) / (time.monotonic() - t_rogue)
        mon.wait(lambda: False, 0.5)
        assert bridge.popen.poll() is None, bridge.output()
        # control: the same rogue with the simulator's stolen key is authenticated and permitted
        # (proves the rogues ran on the bench's domain) -- and pairing still catches it
        n_insider = len(mon.status)
        insider = _rogue(tmp_path, 'stolen_sim_key', sec_env, '/panto/sim_node', child)
        codes['stolen_sim_key'] = insider.wait(60.0)
        outputs['stolen_sim_key'] = insider.output()
        mon.wait(lambda: any('rogue_kinematics_writer' in f for f in mon.faults), 10.0)
        insider_code = bridge.wait(15.0)
    finally:
        for obj in (legit, mon):
            if obj is not None:
                (obj.close if obj is legit else obj.node.shutdown)()
        bridge.signal(2)
        try:
            bridge.wait(15.0)
        finally:
            bridge.kill()
    log = bridge.log.read_text(encoding='utf-8', errors='replace')
    assert plugins == [f'{d}/libdds_security_{p}.so' for d in [os.path.dirname(plugins[0])]
                       for p in ('ac', 'auth', 'crypto')], plugins
    # the honest stack refuses to create the writer; the others never match the bridge
    assert codes['no_write_permission'] == 4, outputs['no_write_permission']
    assert 'ROGUE WRITER REFUSED' in outputs['no_write_permission']
    matched = {}
    for name in ('no_certificate', 'forged_permissions', 'stolen_sim_key'):
        assert codes[name] == 0 and 'ROGUE sent' in outputs[name], outputs[name]
        sent, matched[name] = (int(w) for w in
                               outputs[name].split('ROGUE sent ')[1].split()[::2][:2])
        assert sent > 100, (name, outputs[name])
    assert matched == {'no_certificate': 0, 'forged_permissions': 0, 'stolen_sim_key': 1}, outputs
    assert insider_code == 3 and 'rogue_kinematics_writer' in log     # defence in depth
    after = mon.status[n_before:n_insider]
    assert after and all(s['state'] == 'active' for s in after), [s['state'] for s in after]
    assert all(s['pairing.writer'] == paired and s['pairing.rejected'] == '0'
               and not s['pairing.rogue'] for s in after), after[-1]
    # ... and the bridge names whom DDS Security refused: the stranger and the forger
    last = mon.status[n_insider - 1]
    assert int(last['security.rejected']) >= 2, last
    refused = last['security.rejected_participants']
    assert 'unauthenticated participant' in refused and 'invalid permissions' in refused, refused
    assert log.count('DDS Security refused participant') >= 2, log
    cmds = [abs(float(s['cmd_stroke_m'])) for s in mon.status if s.get('cmd_stroke_m') != 'nan']
    meas = [abs(float(s['stroke_m'])) for s in mon.status if s.get('stroke_m') != 'nan']
    assert cmds and max(cmds) < 1e-4, max(cmds)            # never towards the rogues' 30 mm
    assert meas and max(meas) < 5e-4, max(meas)
    # the legitimate stream is not slowed down by the rogues' attempts
    assert rate_rogue > 0.5 * rate_before, (rate_before, rate_rogue)
    print(f'legit samples/s before {rate_before:.0f}, during the rogues {rate_rogue:.0f}; '
          f'rogue outputs: { {k: v.strip().splitlines()[-1] for k, v in outputs.items()} }')



# ---- the legitimate HIL run is unaffected (issue 14, "How we will know") -------------------------

HIL_S = 2.0                      # [s] sim time of each HIL run


def _hil_bag(bag: Path) -> tuple[dict[int, float], dict[str, str]]:
    """Contact force by sim-time stamp [ns -> N] and the last bench status of a run's bag."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    force, status = {}, {}
    with Reader(bag) as reader:
        for conn, _t, raw in reader.messages():
            if conn.topic == '/panto/contact/force':
                m = ts.deserialize_cdr(raw, conn.msgtype)
                force[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = m.wrench.force.z
            elif conn.topic == '/panto/bench/status':
                m = ts.deserialize_cdr(raw, conn.msgtype)
                status = {kv.key: kv.value for kv in m.status[0].values}
    return force, status


def _hil_start(tmp_path: Path, name: str, env: dict[str, str], keystore: Path | None = None,
               rogues: dict[str, tuple[dict[str, str], str]] | None = None
               ) -> tuple[Proc, dict[str, Proc]]:
    """Start ``panto launch hil`` in lockstep with the bench stepped per request (emulated),
    secured with ``keystore``; ``rogues``: name -> (environment, enclave), each started with
    the graph, publishing 30 mm for ROGUE_S once the run is RUNNING."""
    out = tmp_path / name
    cmd = [sys.executable, '-m', 'panto_ros.cli', 'launch', 'hil', '--mode', 'lockstep',
           '--bench-lockstep', '--duration', str(HIL_S), '--no-progress', '--can-trace', '',
           '--out', str(out)] + (['--secure', str(keystore)] if keystore else [])
    launch = Proc(cmd, env, tmp_path, name)
    procs = {}
    for rogue, (extra, enclave) in (rogues or {}).items():
        renv = dict(env)
        for k in ('ROS_SECURITY_ENABLE', 'ROS_SECURITY_STRATEGY', 'ROS_SECURITY_KEYSTORE'):
            renv.pop(k, None)
        renv.update(extra)
        args = ['--ros-args', '--enclave', enclave] if enclave else []
        procs[rogue] = Proc([sys.executable, str(Path(__file__).resolve().parent
                                                 / '_rogue_publisher.py'), str(ROGUE_S),
                             str(ROGUE_X), str(out / '.sim_progress'), *args], renv,
                            tmp_path, f'{name}_{rogue}')
    return launch, procs


def _hil_finish(tmp_path: Path, name: str, launch: Proc, procs: dict[str, Proc]
                ) -> tuple[int, dict[int, float], dict[str, str], dict[str, tuple[int, str]]]:
    """Wait for a run of :func:`_hil_start`: the launch's exit code, the contact force by
    stamp, the last bench status, each rogue's (exit code, output)."""
    try:
        code = launch.wait(400.0)
        results = {r: (p.wait(30.0), p.output()) for r, p in procs.items()}
    finally:
        for p in (launch, *procs.values()):
            p.kill()
    bag = tmp_path / name / 'bag'
    force, status = _hil_bag(bag) if bag.exists() else ({}, {})
    return code, force, status, results


def _rms(a, b=None) -> float:
    import numpy as np
    a = np.asarray(a, float)
    d = a - (a.mean() if b is None else np.asarray(b, float))
    return float(np.sqrt(np.mean(d * d)))


def hil_comparison(tmp_path: Path, keystore: Path, attacker: Path, env_of) -> None:
    """Two unsecured lockstep HIL runs (their difference is the run-to-run spread), the secured
    run while the three rogues of :func:`rogue_scenario` publish 30 mm, and the control: the same
    no-certificate rogue against an unsecured run (pairing must latch it)."""
    pytest.importorskip('rosbags')
    from panto_ros import security
    sec_env = security.ros_security_env(keystore)
    env = env_of()
    rogues = {'no_certificate': ({}, ''),
              'no_write_permission': (sec_env, '/panto/rogue'),
              'forged_permissions': (dict(sec_env, ROS_SECURITY_KEYSTORE=str(attacker)),
                                     '/panto/rogue')}
    # one after the other (four graphs at once on this test's one vCPU under load: the secured
    # bench's soft start alone took > 30 s, sim_node's start watchdog)
    runs = {}
    for name, ks, rg in (('plain_a', None, None), ('plain_b', None, None),
                         ('secured', keystore, rogues),
                         ('plain_rogue', None, {'no_certificate': rogues['no_certificate']})):
        t0 = time.monotonic()
        runs[name] = _hil_finish(tmp_path, name, *_hil_start(tmp_path, name, env, ks, rg))
        print(f'{name}: exit {runs[name][0]}, {len(runs[name][1])} steps, '
              f'{time.monotonic() - t0:.1f} s')
    n = int(round(HIL_S * 1000))
    for name in ('plain_a', 'plain_b', 'secured'):
        code, force, status, _ = runs[name]
        log = (tmp_path / name / 'damper_bridge_node.log').read_text(errors='replace')
        assert code == 0 and len(force) == n, (name, code, len(force), log[-3000:])
        assert status.get('pairing.rejected') == '0' and not status.get('pairing.rogue'), status
    stamps = sorted(runs['plain_a'][1])
    assert sorted(runs['plain_b'][1]) == stamps == sorted(runs['secured'][1])
    F = {name: [runs[name][1][s] for s in stamps] for name in ('plain_a', 'plain_b', 'secured')}
    # the rogues published during the secured run (its sim time advanced while they did) and
    # never reached the bench; security refused the stranger and the forger
    code, _, status, res = runs['secured']
    assert res['no_write_permission'][0] == 4, res['no_write_permission']
    for rogue in ('no_certificate', 'forged_permissions'):
        rc, out = res[rogue]
        assert rc == 0 and 'ROGUE sent' in out, (rogue, out)
        words = out.split('ROGUE sent ')[1].split()
        sent, matched, during = int(words[0]), int(words[2]), int(words[4])
        assert sent > 100 and matched == 0, (rogue, out)
        # publishing while the run was RUNNING, from its first half on (a quiet host runs the
        # lockstep steps in well under a second: the count of samples is not the measure)
        assert during >= 10 and float(words[6]) <= 0.5 * HIL_S, (rogue, out)
    assert int(status['security.rejected']) >= 2, status
    assert ('unauthenticated participant' in status['security.rejected_participants']
            and 'invalid permissions' in status['security.rejected_participants']), status
    # control: the same rogue without security reaches the bridge and pairing latches it
    code, force, status, res = runs['plain_rogue']
    log = (tmp_path / 'plain_rogue' / 'damper_bridge_node.log').read_text(errors='replace')
    rc, out = res['no_certificate']
    assert rc == 0 and int(out.split('ROGUE sent ')[1].split()[2]) >= 1, out
    assert code == 3 and 'rogue_kinematics_writer' in log and len(force) < n, (code, len(force),
                                                                               log[-2000:])
    spread = _rms(F['plain_a'], F['plain_b'])
    diff = _rms(F['secured'], F['plain_a'])
    sigma = {name: _rms(f) for name, f in F.items()}
    print(f'contact force sigma [N]: {sigma}; RMS(secured - plain_a) {diff:.3g} N, '
          f'RMS(plain_b - plain_a) {spread:.3g} N; control stopped after {len(force)} steps')
    # lockstep with a seeded bench: the spread is zero, and so must the security's effect be
    assert diff <= spread + 1e-9, (diff, spread)


@pytest.mark.slow
def test_secured_hil_run_is_unaffected_by_rogues(tmp_path, keystores) -> None:
    hil_comparison(tmp_path, *keystores, lambda **extra: ros_env('rclpy', **extra))
