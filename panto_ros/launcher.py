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

Before anything starts, the run's arguments are checked by :mod:`panto_ros.runargs` (the same
check as ``panto run``) and the output folder by :mod:`panto_ros.outdir` (a non-empty one only
with ``--overwrite``), so a bad argument starts no process and leaves no folder.

Supervision: every process is watched while the run lasts -- recorder and bench processes
included. A process that exits before sim_node ends, sim_node ending with an error, or a process
that does not stop on SIGINT, is reported with its exit code (or signal) and the last line of
its log, and ``panto launch`` returns non-zero: sim_node's own code when sim_node failed (2 bad
parameter, 3 safe state), otherwise 1. A dead recorder stops the run at once (nothing would be
recorded any more); the loss of the damper is left to sim_node's watchdog (its safe state).
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Any


from panto_ros.errors import PantoError, ParameterError
from panto_ros.middleware.base import CPUS_ENV, RT_PRIORITY_ENV, parse_cpu_list

READY_TIMEOUT_S = 30.0
#: Watchdog slack of the emulated bench (see build_graph) [s].
EMULATED_HIL_WATCHDOGS = {'watchdog.feedback_timeout_s': 0.05, 'watchdog.cycle_overrun_s': 0.05,
                          'emulator.watchdog.command_timeout_s': 0.1, 'target_timeout_s': 0.1}
SIM_REALTIME_TIMEOUT_HIL_S = 0.1
#: ``--bench-lockstep``: the bridge's stale-target watchdog [s]. The bench stands still between
#: requests, so this only decides how soon a vanished simulator's bench is stopped: below
#: sim_node's own lockstep watchdog of the HIL graph (:func:`hil_lockstep_timeout`, 3 s), well
#: above the stalls of a lockstep sim_node on a loaded host (a stale target deactivates the
#: bench and the next request ramps it again: the run would no longer be repeatable).
LOCKSTEP_BENCH_TARGET_TIMEOUT_S = 2.0
#: ``--bench-lockstep``: sim_node's wait for its first answer [s] (the soft start's 2000 cycles
#: of bench time took 12.6-31 s on a loaded one-vCPU host, 65-160 cycles/s: each cycle hands CAN
#: frames between threads; calibrated to twice the slowest).
LOCKSTEP_BENCH_START_TIMEOUT_S = 60.0
#: The bench's time watchdogs that ``hil.launch.py watchdog_s:=S`` sets to S (a slow or shared
#: host): the relaxed ones and the bench heartbeat's (0.5 s in config/bench.yaml).
BENCH_WATCHDOG_KEYS = (*EMULATED_HIL_WATCHDOGS, 'watchdog.heartbeat_timeout_s')
#: Lockstep HIL: sim_node re-sends an unanswered request after this long [s], well inside the
#: bridge's target timeout (0.1 s emulated), so a ramping bridge keeps a fresh target.
HIL_RESEND_S = 0.02
DRAIN_S = 0.5
PROGRESS_FILE = '.sim_progress'
"""sim_node's progress file in the output folder (``t duration state``, 2 Hz)."""

#: Realtime deployment (``--rt-priority P``): each node role's SCHED_FIFO priority relative to P.
#: sim_node's loop is highest; the damper that must answer it within the cycle comes next. Roles
#: whose output is not awaited inside the cycle (catenary_node: realtime sim_node uses the latest
#: k_c; recorder_node) stay on the normal scheduler, which also keeps their CPU time out of the
#: kernel's RT budget (``sched_rt_runtime_us``, 95 % of each second): measured with all three
#: nodes at SCHED_FIFO on one CPU, RT throttling stalled the loop for up to 34 ms.
RT_PRIORITY_OFFSETS = {'sim_node': 0, 'damper_node': -10, 'damper_bridge_node': -10}


#: Roles whose process runs the 1 kHz simulation loop: the CPUs before the '/' of a split
#: placement (``cpus='0/1'``) are theirs; every other role gets the CPUs after it.
LOOP_ROLES = ('sim_node',)


def split_cpus(cpus: str) -> tuple[str, str]:
    """A placement ``'L'`` (every node on cpu-list L) or ``'L/P'`` (sim_node's loop on L, the other
    nodes on P) as ``(loop_cpus, other_cpus)``; '' = no pinning.

    The split form exists for the rclpy backend: its three nodes need about 1.0 ms of CPU per
    1 ms cycle on this VM (measured before the fixed-layout publishes of middleware/cdr.py:
    sim_node 0.59, damper_node 0.24, catenary_node 0.12 ms), more
    than one vCPU's realtime budget (the kernel's ``sched_rt_runtime_us``, 95 %), so on one CPU the
    loop was throttled for 10-50 ms about once a second. The DDS backend (0.53 + 0.20 + 0.13 ms)
    fits on one CPU, where keeping every hand-off on one vCPU is cheaper.

    Raises
    ------
    ParameterError
        Not a cpu-list, or more than one '/'.
    """
    parts = cpus.split('/') if cpus else ['']
    if len(parts) > 2 or (len(parts) == 2 and not all(p.strip() for p in parts)):
        raise ParameterError('cpus', cpus, "must be a cpu-list ('0', '0-1') or LOOP/OTHERS ('0/1')")
    for part in parts:
        if part.strip():
            try:
                parse_cpu_list(part)
            except ValueError as err:
                raise ParameterError('cpus', cpus, str(err)) from None
    loop = parts[0].strip()
    return loop, (parts[1].strip() if len(parts) == 2 else loop)


def all_cpus(cpus: str) -> str:
    """Every CPU a placement (``'L'`` or ``'L/P'``) uses, as one cpu-list ('' = none)."""
    loop, other = split_cpus(cpus)
    used = (parse_cpu_list(loop) if loop else set()) | (parse_cpu_list(other) if other else set())
    return ','.join(map(str, sorted(used)))


def view_cpus(cpus: str) -> str:
    """The CPUs of ``panto view`` for a placement: every CPU of this machine the nodes do not use
    (:func:`panto_ros.view.server.cpus_apart`), or -- when they use all of them, as ``'0/1'`` on
    two CPUs -- the other nodes' CPUs, never the loop's ('' = no pinning)."""
    from panto_ros.view.server import cpus_apart
    apart = cpus_apart(all_cpus(cpus))
    loop, other = split_cpus(cpus)
    return apart or (other if other != loop else '')


def realtime_env(role: str, rt_priority: int = 0, cpus: str = '') -> dict[str, str]:
    """Environment overrides that put one node process of ``role`` into the realtime deployment.

    ``rt_priority`` P (1..99; 0 = leave the scheduling alone): ``PANTO_RT_PRIORITY`` of the role
    is P plus its :data:`RT_PRIORITY_OFFSETS` entry (at least 1), or 0 (normal scheduling) for a
    role not listed there. ``cpus`` (empty = leave alone): a cpu-list such as ``'0'`` is
    ``PANTO_CPUS`` of every role -- on a 2-vCPU VM the whole graph on one vCPU keeps every
    hand-off on one CPU (no cross-CPU wake-up of a halted vCPU, see the README); ``'0/1'`` puts
    the :data:`LOOP_ROLES` on CPU 0 and every other role on CPU 1 (see :func:`split_cpus`).

    Raises
    ------
    ParameterError
        ``rt_priority`` out of 0..99 or ``cpus`` not a placement.
    """
    env: dict[str, str] = {}
    if not 0 <= int(rt_priority) <= 99:
        raise ParameterError('rt_priority', rt_priority, 'must be 0 (off) or 1..99')
    if rt_priority:
        offset = RT_PRIORITY_OFFSETS.get(role)
        env[RT_PRIORITY_ENV] = '0' if offset is None else str(max(1, int(rt_priority) + offset))
    loop, other = split_cpus(cpus)
    mine = loop if role in LOOP_ROLES else other
    if mine:
        env[CPUS_ENV] = mine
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
        elif v == '':
            v = "''"                    # rcl refuses an empty '-p NAME:=' (YAML: the empty string)
        argv += ['-p', f'{k}:={v}']
    return argv


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``panto launch``."""
    p.add_argument('graph', choices=('sim', 'hil'), help='sim: virtual damper; hil: CAN bridge to a bench')
    p.add_argument('--duration', type=float, default=None, help='simulated time [s] (default: scenario)')
    p.add_argument('--out', default=None, help='output folder; the bag is written to OUT/bag')
    p.add_argument('--scenario', default='operating')
    p.add_argument('--case', type=int, default=2)
    p.add_argument('--speed', type=float, default=None, help="km/h (default: the scenario's)")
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
    p.add_argument('--watchdog-s', type=float, default=None, metavar='S',
                   help='hil: every time watchdog of the bench (BENCH_WATCHDOG_KEYS: feedback, '
                        'cycle, heartbeat, target, emulator command) set to S s (0 < S <= 1), for '
                        "a slow or shared host; hil.launch.py's watchdog_s:=S")
    p.add_argument('--rt-priority', type=int, default=0,
                   help='realtime deployment: SCHED_FIFO priority P of sim_node (damper/bridge P-10, '
                        'catenary and recorder normal); 0 = off')
    p.add_argument('--cpus', default='', help="realtime deployment: CPUs of every node process "
                   "(a cpu-list, e.g. '0'), or LOOP/OTHERS ('0/1': sim_node on 0, the other nodes "
                   "on 1; for the rclpy backend, see README); empty = all")
    p.add_argument('--view', nargs='?', type=int, const=8765, default=None, metavar='PORT',
                   help='also run panto view (live page + Foxglove WebSocket on 127.0.0.1:PORT, 8765)')
    from panto_ros.bench.launch import add_hil_arguments   # --can-trace, --inject-* (bench's)
    add_hil_arguments(p)
    from panto_ros.outdir import add_overwrite_argument
    add_overwrite_argument(p)
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    p.add_argument('--secure', default='', metavar='KEYSTORE',
                   help='DDS Security: every node authenticated with its enclave /panto/<node> of '
                        'KEYSTORE (panto security init), access control enforced; rclpy backend only')


def build_graph(args: argparse.Namespace, out: str) -> list[Proc]:
    """The processes of the graph, recorder first, sim_node last."""
    common = {'params_file': args.params_file, 'case': args.case}
    dur = -1.0 if args.duration is None else args.duration
    speed = -1.0 if args.speed is None else args.speed
    if args.graph != 'hil' and getattr(args, 'watchdog_s', None) is not None:
        raise ParameterError('--watchdog-s', args.watchdog_s, 'only the hil graph has bench watchdogs')
    procs = [Proc('recorder_node', _node_cmd('panto_ros.nodes.recorder_node', {
        'bag_path': os.path.join(out, 'bag'), 'ready_file': os.path.join(out, '.recorder_ready')})),
             Proc('catenary_node', _node_cmd('panto_ros.nodes.catenary_node', dict(
                 common, scenario=args.scenario, speed_kmh=speed)))]
    loops = ['sim_node']            # the graph's 1 kHz loop threads (each spins before its deadlines)
    if args.graph == 'sim':
        spec = {'model': args.damper} if not os.path.exists(args.damper) else {'damper_model': args.damper}
        procs.append(Proc('damper_node', _node_cmd('panto_ros.nodes.damper_node', dict(common, **spec))))
    else:
        from panto_ros.bench.launch import hil_processes   # the bench package owns its wiring
        try:
            bench = hil_processes(args, out)
        except ValueError as err:           # a bad bench option: a message, not a traceback
            if isinstance(err, PantoError):
                raise
            raise ParameterError('bench', getattr(args, 'bench_interface', '') or 'emulated',
                                 str(err)) from None
        watchdog_s = getattr(args, 'watchdog_s', None)
        if watchdog_s is not None and not 0.0 < watchdog_s <= 1.0:   # (NaN fails too)
            raise ParameterError('--watchdog-s', watchdog_s, 'must be in 0 < S <= 1 s')
        for name, module, params in bench:
            emulated = bool(params.get('emulator.enabled'))
            if emulated:
                # Emulated bench on a shared, non-real-time host: three 1 kHz Python loops
                # (sim, bridge, emulator) compete for two cores, so the watchdogs get slack that a
                # real bench on an RT host does not need (there keep config/bench.yaml's 10/20 ms).
                params = dict(params, **EMULATED_HIL_WATCHDOGS)
            if watchdog_s is not None:           # the user's slack, over the emulated one
                params = dict(params, **dict.fromkeys(BENCH_WATCHDOG_KEYS, watchdog_s))
            if emulated:
                if params.get('lockstep'):
                    # bench stepped per request: it stands still while sim_node waits, so a
                    # stale target only tells that the simulator is gone (then stop the bench)
                    params['target_timeout_s'] = LOCKSTEP_BENCH_TARGET_TIMEOUT_S
                loops.append('bench emulator')
            loops.append(name)
            procs.append(Proc(name, _node_cmd(module, params)))
    watchdog = {} if args.graph != 'hil' else {'realtime_timeout_s': SIM_REALTIME_TIMEOUT_HIL_S,
                                                'lockstep_timeout_s': hil_lockstep_timeout(),
                                                'resend_s': HIL_RESEND_S}
    if args.graph == 'hil' and getattr(args, 'bench_lockstep', False):
        # the bench's soft start runs on its own clock, as fast as the host steps it
        watchdog['start_timeout_s'] = LOCKSTEP_BENCH_START_TIMEOUT_S
    if getattr(args, 'realtime_timeout', None) is not None:
        watchdog = {'realtime_timeout_s': float(args.realtime_timeout)}
    procs.append(Proc('sim_node', _node_cmd('panto_ros.nodes.sim_node', dict(
        common, scenario=args.scenario, speed_kmh=speed, duration=dur, mode=args.mode,
        wait_for_subscribers=1, safe_hold_s=2.0, progress_file=os.path.join(out, PROGRESS_FILE),
        wait_for_view=getattr(args, 'view', None) is not None, **watchdog))))
    if getattr(args, 'view', None) is not None:     # the live view: its own process, normal scheduler
        procs.insert(1, Proc('view', [sys.executable, '-m', 'panto_ros.view', '--port', str(args.view)]))
    cpus = getattr(args, 'cpus', '')
    for p in procs:
        p.env = realtime_env(p.name, getattr(args, 'rt_priority', 0), cpus)
        if p.name == 'view':                      # off the loops' CPUs (view_cpus)
            p.env = realtime_env(p.name, getattr(args, 'rt_priority', 0), view_cpus(cpus))
    require_cpus_for_loops(cpus, loops)
    if getattr(args, 'secure', ''):
        secure_graph(procs, args.secure)
    return procs


def view_command(port: int) -> list[str]:
    """The live viewer's command (``panto view --port PORT``; 0: a free port, logged) for
    ``view:=true`` on the ROS 2 launch files (:func:`panto_ros.ros_launch.view_process`); the same
    as :func:`build_graph` starts for ``panto launch --view``."""
    return [sys.executable, '-m', 'panto_ros.view', '--port', str(int(port))]


def view_env(rt_priority: int, cpus: str) -> dict[str, str]:
    """The viewer's environment: normal scheduling, off the loops' CPUs of the placement
    ``cpus`` (:func:`view_cpus`), as :func:`build_graph` gives it."""
    return realtime_env('view', rt_priority, view_cpus(cpus))


def secure_graph(procs: list[Proc], keystore: str) -> None:
    """Run every process as its enclave ``/panto/<name>`` of ``keystore``, security enforced.

    Raises
    ------
    PantoError
        The nodes would run on the DDS backend (no security there), or an enclave is missing.
    """
    from panto_ros.middleware.base import select_backend
    from panto_ros import security
    if select_backend() != 'rclpy' and not security.dds_binding_can_secure():
        raise ParameterError('--secure', keystore, 'DDS Security needs the rclpy backend (a sourced '
                             'ROS 2 Jazzy with rmw_cyclonedds_cpp) or the cyclonedds 0.10.2 binding '
                             'built on Debian\'s Cyclone DDS; the PyPI cyclonedds wheel has no '
                             'security plugins (README "Security of a HIL setup")')
    for p in procs:
        enclave = security.node_enclave(p.name)
        security.check_enclave(keystore, enclave)
        p.env.update(security.ros_security_env(keystore))
        if '--ros-args' in p.argv:
            p.argv += ['--enclave', enclave]
        else:                                     # panto view: rcl's override variable
            p.env['ROS_SECURITY_ENCLAVE_OVERRIDE'] = enclave


def hil_lockstep_timeout() -> float:
    """sim_node's lockstep watchdog in the HIL graph [s]: the bridge's soft start + 1 s.

    A bench bridge answers only while ACTIVE: at the start (sim_node's first step waits
    ``start_timeout_s`` for it) and again after it deactivated because the kinematics stalled
    for its ``target_timeout_s`` (on a loaded host a lockstep sim_node can stall that long). In
    lockstep the graph's time stands still meanwhile, so sim_node waits out one soft start
    instead of entering its safe state after 1 s; a dead bridge is still detected, within
    this time. (Realtime keeps its 0.1 s watchdog.)
    """
    from panto_ros.bench.bridge import BRIDGE_SCHEMA
    return float(BRIDGE_SCHEMA['soft_start.duration_s'].default) + 1.0


def require_cpus_for_loops(cpus: str, loops: list[str]) -> None:
    """Refuse a cpu-list with fewer CPUs than the graph has 1 kHz loops (empty: no pinning).

    Each loop spins the last ``spin_s`` (0.3 ms) before its deadlines, so two or three of them on
    one CPU fill it; measured: sim_node, bridge and emulator on one vCPU under --rt-priority 30
    -> a 54 ms bridge cycle overrun and a safe stop within 5 s.
    """
    if cpus and len(parse_cpu_list(all_cpus(cpus))) < len(loops):
        raise ParameterError('cpus', cpus, f'{len(loops)} 1 kHz loops ({", ".join(loops)}) need '
                                           f'at least {len(loops)} CPUs')


def _start(p: Proc, out: str, env: dict[str, str]) -> None:
    p.log = os.path.join(out, f'{p.name}.log')
    p.logfile = open(p.log, 'w', encoding='utf-8')
    p.popen = subprocess.Popen(p.argv, stdout=p.logfile, stderr=subprocess.STDOUT, env=dict(env, **p.env),
                               start_new_session=True)


def _stop(p: Proc, timeout: float = 10.0) -> str:
    """SIGINT, then SIGTERM, then SIGKILL; return why it had to be forced ('' if it was not)."""
    reason = ''
    if p.popen is None:
        return reason
    if p.popen.poll() is None:
        p.popen.send_signal(signal.SIGINT)
        try:
            p.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            reason = f'did not stop within {timeout:g} s of SIGINT; terminated'
            p.popen.terminate()
            try:
                p.popen.wait(5.0)
            except subprocess.TimeoutExpired:
                reason = f'did not stop within {timeout:g} s of SIGINT nor 5 s of SIGTERM; killed'
                p.popen.kill()
                p.popen.wait()
    if p.logfile:
        p.logfile.close()
        p.logfile = None
    return reason


class LaunchError(PantoError):
    """A process of the graph could not be started or ready."""


def validate_launch_args(args: argparse.Namespace) -> Any:
    """Check the run's arguments (:func:`panto_ros.runargs.validate_run_args`) and ``--out``;
    resolve the duration and speed into ``args`` so every node runs exactly what was checked."""
    from panto_ros.runargs import validate_run_args
    ra = validate_run_args(args.scenario, case=args.case, speed_kmh=args.speed,
                           duration=args.duration,
                           damper=args.damper if args.graph == 'sim' else None,
                           params_file=args.params_file or None, out=args.out,
                           overwrite=getattr(args, 'overwrite', False))
    args.duration, args.speed = ra.duration, ra.speed_kmh
    return ra


def last_log_line(path: str, limit: int = 64 * 1024) -> str:
    """The last non-empty line of a log file ('' if none or unreadable)."""
    try:
        with open(path, 'rb') as fh:
            fh.seek(0, os.SEEK_END)
            fh.seek(max(0, fh.tell() - limit))
            lines = fh.read().decode('utf-8', 'replace').splitlines()
    except OSError:
        return ''
    for line in reversed(lines):
        line = line.strip()
        if line and not line.startswith('\r'):
            return line
    return ''


def describe_exit(code: int | None) -> str:
    """'exit 3' or 'killed by SIGKILL' for a Popen return code."""
    if code is None:
        return 'still running'
    if code < 0:
        try:
            return f'killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'killed by signal {-code}'
    return f'exit {code}'


@dataclass
class Failure:
    """One process that failed: name, return code, what happened, its log's last line."""

    name: str
    code: int | None
    what: str
    last_line: str
    log: str

    def message(self) -> str:
        line = f'; last log line: {self.last_line}' if self.last_line else ''
        return f'{self.name} {self.what} ({describe_exit(self.code)}){line} [log: {self.log}]'


class _Progress:
    """Simulated time of sim_node as a tqdm bar (the display of reproduce and sweep)."""

    def __init__(self, path: str, total: float, enabled: bool, desc: str) -> None:
        from panto_ros.studies.sweep import _progress
        self.path = path
        self.bar = _progress(total, enabled, desc, unit='s', bar_format=(
            '{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s simulated [{elapsed}<{remaining}]'))
        self.done = 0.0

    def update(self) -> None:
        if self.bar is None:
            return
        try:
            with open(self.path, encoding='ascii') as fh:
                t = float(fh.readline().split()[0])
        except (OSError, ValueError, IndexError):
            return
        if t > self.done:
            self.bar.update(round(t - self.done, 3))
            self.done = t

    def close(self) -> None:
        if self.bar is not None:
            self.update()
            self.bar.close()


def launch(args: argparse.Namespace) -> int:
    """Run the graph; return 0, sim_node's exit code, 1 (another process failed) or 130."""
    out = args.out or time.strftime('panto_launch_%Y%m%d-%H%M%S')
    args.out = out
    validate_launch_args(args)             # bad arguments fail here: no process, no folder
    procs = build_graph(args, out)         # bad options fail here, before anything is created
    from panto_ros.outdir import prepare_out_dir
    from panto_ros.runargs import input_paths
    prepare_out_dir(out, overwrite=getattr(args, 'overwrite', False), inputs=input_paths(
        args.scenario, args.damper if args.graph == 'sim' else None, args.params_file or None))
    env = dict(os.environ)
    env.setdefault('PYTHONUNBUFFERED', '1')
    recorder, sim, others = procs[0], procs[-1], procs[1:-1]
    watched = procs[:-1]                   # every process but sim_node, recorder included
    failures: list[Failure] = []
    interrupted = False

    def failed(p: Proc, what: str) -> Failure:
        f = Failure(p.name, p.popen.returncode if p.popen else None, what, last_log_line(p.log), p.log)
        failures.append(f)
        print(f'panto launch: {f.message()}', file=sys.stderr)
        return f

    def on_signal(signum: int, _frame: object) -> None:
        raise KeyboardInterrupt

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    progress = _Progress(os.path.join(out, PROGRESS_FILE), float(args.duration),
                         not getattr(args, 'no_progress', False), f'launch {args.graph}')
    code = 1
    stop_reasons: dict[str, str] = {}
    try:
        _start(recorder, out, env)
        ready = os.path.join(out, '.recorder_ready')
        t0 = time.monotonic()
        while not os.path.exists(ready):
            if recorder.popen.poll() is not None:
                raise LaunchError(failed(recorder, 'exited before it was ready').message())
            if time.monotonic() - t0 > READY_TIMEOUT_S:
                raise LaunchError(failed(recorder, f'not ready within {READY_TIMEOUT_S:g} s').message())
            time.sleep(0.05)
        for p in others:
            _start(p, out, env)
        _start(sim, out, env)
        t_start = time.monotonic()
        alive = list(watched)
        while sim.popen.poll() is None:
            for p in [p for p in alive if p.popen.poll() is not None]:
                alive.remove(p)
                what = f'exited {time.monotonic() - t_start:.1f} s into the run'
                if p is recorder:
                    failed(p, what + '; the run is stopped (nothing would be recorded)')
                    raise _StopRun
                failed(p, what + '; sim_node handles the loss')
            progress.update()
            time.sleep(0.05)
        code = sim.popen.returncode
        time.sleep(DRAIN_S)
        for p in [p for p in alive if p.popen.poll() is not None]:
            failed(p, 'exited before the end of the run')
    except _StopRun:
        code = 1
    except LaunchError:
        code = 1
    except KeyboardInterrupt:
        interrupted = True
        code = 130
    finally:
        progress.close()
        for p in [sim] + list(reversed(procs[1:-1])) + [recorder]:
            reason = _stop(p)
            if reason:
                stop_reasons[p.name] = reason
        for s, h in old.items():
            signal.signal(s, h)
    reported = {f.name for f in failures}
    for p in procs:
        if p.popen is None or p.name in reported:
            continue
        rc = p.popen.returncode
        if p.name in stop_reasons:
            failed(p, stop_reasons[p.name])
        elif p is sim and rc not in (0, None) and not interrupted:
            failed(p, {2: 'refused a parameter', 3: 'ended in the safe state'}.get(rc, 'failed'))
        elif p is not sim and rc not in (0, None):
            failed(p, 'failed when stopped')
    if not interrupted and failures and code == 0:
        code = 1
    bag = os.path.join(out, 'bag')
    state = 'interrupted; ' if interrupted else ''
    if any(f.name == 'recorder_node' for f in failures):
        from panto_ros.cli import SUBCOMMANDS
        hint = f' (try: panto bag recover {bag})' if 'bag' in SUBCOMMANDS else ''
        state += f'the bag was not closed by recorder_node{hint}; '
    sim_end = describe_exit(sim.popen.returncode) if sim.popen else 'not started'
    print(f'panto launch {args.graph}: {state}sim_node {sim_end}; exit code {code}; bag {bag}; '
          f'logs in {out}')
    lost = recorded_losses(bag)
    if lost:
        why = (' (realtime: the loop does not wait for the recorder)'
               if getattr(args, 'mode', '') == 'realtime' else '')
        print(f'panto launch {args.graph}: WARNING: the bag misses {lost["steps"]} step(s){why}: '
              + ', '.join(f'{t} {n}' for t, n in lost['topics'].items()), file=sys.stderr)
    if failures and not interrupted:
        print(f'panto launch {args.graph}: FAILED: ' + '; '.join(f.message() for f in failures),
              file=sys.stderr)
    return code


def recorded_losses(bag: str) -> dict[str, Any] | None:
    """The steps recorder_node counted as lost, from the bag's ``metadata.yaml`` (its
    ``custom_data`` ``panto_ros.lost_steps`` and ``panto_ros.lost:<topic>``): ``{'steps': N,
    'topics': {topic: n}}``, or None when nothing was lost or the bag has no such record (not
    closed, or written by another recorder)."""
    import yaml
    try:
        with open(os.path.join(bag, 'metadata.yaml'), encoding='utf-8') as fh:
            meta = yaml.safe_load(fh) or {}
        custom = (meta.get('rosbag2_bagfile_information') or {}).get('custom_data') or {}
        steps = int(custom.get('panto_ros.lost_steps', 0))
        topics = {k.split(':', 1)[1]: int(v) for k, v in custom.items()
                  if k.startswith('panto_ros.lost:')}
    except (OSError, ValueError, AttributeError, yaml.YAMLError):
        return None
    return {'steps': steps, 'topics': topics} if steps else None


class _StopRun(Exception):
    """Internal: a process the run cannot go on without has failed."""


def main(args: argparse.Namespace) -> int:
    """``panto launch``."""
    return launch(args)


if __name__ == '__main__':  # pragma: no cover
    parser = argparse.ArgumentParser(prog='panto launch')
    add_arguments(parser)
    sys.exit(main(parser.parse_args(sys.argv[1:])))
