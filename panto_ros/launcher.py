"""``panto launch sim|hil``: the node graph as separate processes, where ROS 2 is absent.

The same graph as ``launch/sim.launch.py`` / ``launch/hil.launch.py``, started as plain processes
(the nodes pick Cyclone DDS with ROS 2 wire conventions on loopback when rclpy is missing) and
recorded into ``DIR/bag`` (rosbag2, MCAP) by recorder_node:

1. recorder_node starts first and reports ready (all subscriptions exist);
2. catenary_node, then damper_node (``sim``) or damper_bridge_node (+ bench_emulator when no
   bench is named; ``hil``);
3. sim_node waits until its peers and the recorder have matched, runs the scenario, and exits;
4. the others get SIGINT after a short drain; recorder_node closes the bag last.

Ctrl-C (or SIGTERM) stops every process the same way and leaves a readable bag.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field


from panto_ros.errors import PantoError, ParameterError
from panto_ros.middleware.base import CPUS_ENV, RT_PRIORITY_ENV, parse_cpu_list

READY_TIMEOUT_S = 30.0
#: Watchdog slack of the emulated bench (see build_graph) [s].
EMULATED_HIL_WATCHDOGS = {'watchdog.feedback_timeout_s': 0.05, 'watchdog.cycle_overrun_s': 0.05,
                          'emulator.watchdog.command_timeout_s': 0.1, 'target_timeout_s': 0.1}
SIM_REALTIME_TIMEOUT_HIL_S = 0.1
DRAIN_S = 0.5

#: Realtime deployment (``--rt-priority P``): each node role's SCHED_FIFO priority relative to P.
#: sim_node's loop is highest; the damper that must answer it within the cycle comes next. Roles
#: whose output is not awaited inside the cycle (catenary_node: realtime sim_node uses the latest
#: k_c; recorder_node) stay on the normal scheduler, which also keeps their CPU time out of the
#: kernel's RT budget (``sched_rt_runtime_us``, 95 % of each second): measured with all three
#: nodes at SCHED_FIFO on one CPU, RT throttling stalled the loop for up to 34 ms.
RT_PRIORITY_OFFSETS = {'sim_node': 0, 'damper_node': -10, 'damper_bridge_node': -10}


def realtime_env(role: str, rt_priority: int = 0, cpus: str = '') -> dict[str, str]:
    """Environment overrides that put one node process of ``role`` into the realtime deployment.

    ``rt_priority`` P (1..99; 0 = leave the scheduling alone): ``PANTO_RT_PRIORITY`` of the role
    is P plus its :data:`RT_PRIORITY_OFFSETS` entry (at least 1), or 0 (normal scheduling) for a
    role not listed there. ``cpus`` (a cpu-list such as ``'0'``; empty = leave alone):
    ``PANTO_CPUS`` of every role -- on a 2-vCPU VM the whole graph on one vCPU keeps every
    hand-off on one CPU (no cross-CPU wake-up of a halted vCPU, see the README).

    Raises
    ------
    ParameterError
        ``rt_priority`` out of 0..99 or ``cpus`` not a cpu-list.
    """
    env: dict[str, str] = {}
    if not 0 <= int(rt_priority) <= 99:
        raise ParameterError('rt_priority', rt_priority, 'must be 0 (off) or 1..99')
    if rt_priority:
        offset = RT_PRIORITY_OFFSETS.get(role)
        env[RT_PRIORITY_ENV] = '0' if offset is None else str(max(1, int(rt_priority) + offset))
    if cpus:
        try:
            parse_cpu_list(cpus)
        except ValueError as err:
            raise ParameterError('cpus', cpus, str(err)) from None
        env[CPUS_ENV] = cpus
    return env


@dataclass
class Proc:
    name: str
    argv: list[str]
    popen: subprocess.Popen | None = None
    log: str = ''
    logfile: object = field(default=None, repr=False)
    env: dict[str, str] = field(default_factory=dict)


def _node_cmd(module: str, params: dict[str, object]) -> list[str]:
    argv = [sys.executable, '-m', module, '--ros-args']
    for k, v in params.items():
        if isinstance(v, bool):
            v = 'true' if v else 'false'
        argv += ['-p', f'{k}:={v}']
    return argv


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``panto launch``."""
    p.add_argument('graph', choices=('sim', 'hil'), help='sim: virtual damper; hil: CAN bridge to a bench')
    p.add_argument('--duration', type=float, default=None, help='simulated time [s] (default: scenario)')
    p.add_argument('--out', default=None, help='output folder; the bag is written to OUT/bag')
    p.add_argument('--scenario', default='operating')
    p.add_argument('--case', type=int, default=2)
    p.add_argument('--speed', type=float, default=-1.0, help='km/h; negative: the scenario\'s')
    p.add_argument('--mode', default='lockstep', choices=('lockstep', 'realtime'))
    p.add_argument('--damper', default='simplified', help='damper_node model or model file (sim graph)')
    p.add_argument('--params-file', default='', help='pantograph parameter YAML')
    p.add_argument('--bench-interface', default='', help='hil: python-can interface of a real bench '
                   '(e.g. socketcan); empty: start bench_emulator on a virtual bus')
    p.add_argument('--bench-channel', default='', help='hil: CAN channel (e.g. can0)')
    p.add_argument('--emulator-delay', type=float, default=0.0, help='hil: emulated transport delay [s]')
    p.add_argument('--compensation', action='store_true', help='hil: switch on delay compensation')
    p.add_argument('--realtime-timeout', type=float, default=None,
                   help="realtime: sim_node's damper-force watchdog [s] (default: sim_node's 0.02; "
                        f'{SIM_REALTIME_TIMEOUT_HIL_S} for an emulated bench)')
    p.add_argument('--rt-priority', type=int, default=0,
                   help='realtime deployment: SCHED_FIFO priority P of sim_node (damper/bridge P-10, '
                        'catenary and recorder normal); 0 = off')
    p.add_argument('--cpus', default='', help="realtime deployment: CPUs of every node process "
                   "(a cpu-list, e.g. '0'); empty = all")
    p.add_argument('--view', nargs='?', type=int, const=8765, default=None, metavar='PORT',
                   help='also run panto view (live page + Foxglove WebSocket on 127.0.0.1:PORT, 8765)')


def build_graph(args: argparse.Namespace, out: str) -> list[Proc]:
    """The processes of the graph, recorder first, sim_node last."""
    common = {'params_file': args.params_file, 'case': args.case}
    dur = -1.0 if args.duration is None else args.duration
    procs = [Proc('recorder_node', _node_cmd('panto_ros.nodes.recorder_node', {
        'bag_path': os.path.join(out, 'bag'), 'ready_file': os.path.join(out, '.recorder_ready')})),
             Proc('catenary_node', _node_cmd('panto_ros.nodes.catenary_node', dict(
                 common, scenario=args.scenario, speed_kmh=args.speed)))]
    loops = ['sim_node']            # the graph's 1 kHz loop threads (each spins before its deadlines)
    if args.graph == 'sim':
        spec = {'model': args.damper} if not os.path.exists(args.damper) else {'damper_model': args.damper}
        procs.append(Proc('damper_node', _node_cmd('panto_ros.nodes.damper_node', dict(common, **spec))))
    else:
        from panto_ros.bench.launch import hil_processes   # the bench package owns its wiring
        for name, module, params in hil_processes(args):
            if params.get('emulator.enabled'):
                # Emulated bench on a shared, non-real-time host: three 1 kHz Python loops
                # (sim, bridge, emulator) compete for two cores, so the watchdogs get slack that a
                # real bench on an RT host does not need (there keep config/bench.yaml's 10/20 ms).
                params = dict(params, **EMULATED_HIL_WATCHDOGS)
                loops.append('bench emulator')
            loops.append(name)
            procs.append(Proc(name, _node_cmd(module, params)))
    watchdog = {} if args.graph != 'hil' else {'realtime_timeout_s': SIM_REALTIME_TIMEOUT_HIL_S}
    if getattr(args, 'realtime_timeout', None) is not None:
        watchdog = {'realtime_timeout_s': float(args.realtime_timeout)}
    procs.append(Proc('sim_node', _node_cmd('panto_ros.nodes.sim_node', dict(
        common, scenario=args.scenario, speed_kmh=args.speed, duration=dur, mode=args.mode,
        wait_for_subscribers=1, safe_hold_s=2.0, **watchdog))))
    if getattr(args, 'view', None) is not None:     # the live view: its own process, normal scheduler
        procs.insert(1, Proc('view', [sys.executable, '-m', 'panto_ros.view', '--port', str(args.view)]))
    cpus = getattr(args, 'cpus', '')
    for p in procs:
        p.env = realtime_env(p.name, getattr(args, 'rt_priority', 0), cpus)
        if p.name == 'view':                      # off the loops' CPUs (panto_ros.view.server)
            from panto_ros.view.server import cpus_apart
            p.env = realtime_env(p.name, getattr(args, 'rt_priority', 0), cpus_apart(cpus))
    require_cpus_for_loops(cpus, loops)
    return procs


def require_cpus_for_loops(cpus: str, loops: list[str]) -> None:
    """Refuse a cpu-list with fewer CPUs than the graph has 1 kHz loops (empty: no pinning).

    Each loop spins the last ``spin_s`` (0.3 ms) before its deadlines, so two or three of them on
    one CPU fill it; measured: sim_node, bridge and emulator on one vCPU under --rt-priority 30
    -> a 54 ms bridge cycle overrun and a safe stop within 5 s.
    """
    if cpus and len(parse_cpu_list(cpus)) < len(loops):
        raise ParameterError('cpus', cpus, f'{len(loops)} 1 kHz loops ({", ".join(loops)}) need '
                                           f'at least {len(loops)} CPUs')


def _start(p: Proc, out: str, env: dict[str, str]) -> None:
    p.log = os.path.join(out, f'{p.name}.log')
    p.logfile = open(p.log, 'w', encoding='utf-8')
    p.popen = subprocess.Popen(p.argv, stdout=p.logfile, stderr=subprocess.STDOUT, env=dict(env, **p.env),
                               start_new_session=True)


def _stop(p: Proc, timeout: float = 10.0) -> int | None:
    if p.popen is None:
        return None
    if p.popen.poll() is None:
        p.popen.send_signal(signal.SIGINT)
        try:
            p.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            p.popen.terminate()
            try:
                p.popen.wait(5.0)
            except subprocess.TimeoutExpired:
                p.popen.kill()
                p.popen.wait()
    if p.logfile:
        p.logfile.close()
    return p.popen.returncode


def launch(args: argparse.Namespace) -> int:
    """Run the graph; return sim_node's exit code (130 when interrupted)."""
    out = args.out or time.strftime('panto_launch_%Y%m%d-%H%M%S')
    if os.path.exists(os.path.join(out, 'bag')):
        raise PantoError(f'{os.path.join(out, "bag")} exists: the recorder never overwrites a bag')
    procs = build_graph(args, out)          # bad options fail here, before anything is created
    os.makedirs(out, exist_ok=True)
    env = dict(os.environ)
    env.setdefault('PYTHONUNBUFFERED', '1')
    recorder, sim, others = procs[0], procs[-1], procs[1:-1]
    interrupted = False

    def on_signal(signum: int, _frame: object) -> None:
        raise KeyboardInterrupt

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    code = 1
    try:
        _start(recorder, out, env)
        ready = os.path.join(out, '.recorder_ready')
        t0 = time.monotonic()
        while not os.path.exists(ready):
            if recorder.popen.poll() is not None:
                raise PantoError(f'recorder_node exited ({recorder.popen.returncode}); see {recorder.log}')
            if time.monotonic() - t0 > READY_TIMEOUT_S:
                raise PantoError(f'recorder_node not ready within {READY_TIMEOUT_S:g} s; see {recorder.log}')
            time.sleep(0.05)
        for p in others:
            _start(p, out, env)
        _start(sim, out, env)
        while sim.popen.poll() is None:
            dead = [p for p in others if p.popen.poll() is not None]
            if dead:
                print(f'panto launch: {dead[0].name} exited ({dead[0].popen.returncode}); '
                      f'sim_node handles the loss (see {dead[0].log})', file=sys.stderr)
                others = [p for p in others if p not in dead]
            time.sleep(0.05)
        code = sim.popen.returncode
        time.sleep(DRAIN_S)
    except KeyboardInterrupt:
        interrupted = True
        code = 130
    finally:
        for p in [sim] + list(reversed(procs[1:-1])) + [recorder]:
            _stop(p)
        for s, h in old.items():
            signal.signal(s, h)
    bag = os.path.join(out, 'bag')
    print(f'panto launch {args.graph}: {"interrupted; " if interrupted else ""}sim_node exit {code}; '
          f'bag {bag}; logs in {out}')
    return code


def main(args: argparse.Namespace) -> int:
    """``panto launch``."""
    return launch(args)


if __name__ == '__main__':  # pragma: no cover
    parser = argparse.ArgumentParser(prog='panto launch')
    add_arguments(parser)
    sys.exit(main(parser.parse_args(sys.argv[1:])))
