"""damper_bridge_node: put a real damper (on a bench, over CAN) into the simulated pantograph.

Subscribes ``/panto/damper/kinematics`` (the stroke x and rate x_dot sim_node computes) and
``/panto/estop``; commands the bench at 1 kHz from its own loop thread (absolute deadlines,
:class:`~panto_ros.sim.realtime.PeriodicLoop`) through :class:`~panto_ros.bench.bridge.BenchBridge`
(clamps, soft start from the measured position, watchdogs, CRC and alive counters, delay
measurement and optional compensation); publishes the measured force on
``/panto/damper/force`` -- the topic and type of damper_node, so sim_node cannot tell them
apart -- plus ``/panto/bench/status``, ``/panto/bench/temperature``, ``/panto/bench/fault`` and
``/panto/bench/delay`` at 10 Hz.

Safety on this path:

* the force is published only while the bridge is ACTIVE with valid feedback: a latched fault,
  stale feedback or an e-stop stops the force stream, and sim_node's watchdog then enters its
  own safe state;
* the target is held if kinematics stop arriving; after ``target_timeout_s`` without a target
  the bridge is deactivated (safe stop on the bench);
* a NaN or out-of-range target is never turned into a command (the bridge's input checks);
* only one writer of the kinematics commands the bench (:mod:`panto_ros.bench.pairing`,
  ``pairing.*``): samples of any other are dropped and counted (status ``pairing.*``), a second
  writer latches ``rogue_kinematics_writer``;
* secured (``ROS_SECURITY_ENABLE=true``, rclpy backend): whom DDS Security refused -- an
  unauthenticated participant, one with invalid permissions -- is logged (WARN) and counted on the
  status (``security.rejected``, ``security.rejected_participants``), read from Cyclone's
  discovery trace (:class:`panto_ros.security.RejectionLog`); such writers never reach pairing;
* a latched fault is held (SAFE_STOP commands) for ``fault_exit_s`` and the node then exits with
  code 3, its last log line naming the fault, so a launcher sees it (negative: stay up).

End of a run: when ``/panto/sim/status`` says DONE (or the kinematics writer has left) the
missing kinematics are the normal end -- the bridge deactivates (controlled stop) and logs INFO;
only a loss while the simulation still runs is an ERROR.

Lockstep bench (``lockstep: true``, the in-process emulator only; ``panto launch hil --mode
lockstep --bench-lockstep``): the bridge and the emulator keep their own clock, advanced one
period per cycle, instead of wall time, and while the bridge is ACTIVE a cycle runs only for a
kinematics sample with a new stamp -- the bench answers each request of a lockstep sim_node with
the force measured after one cycle, as :func:`panto_ros.bench.hil.run_hil_lockstep` does in one
process, so a HIL run over DDS is repeatable to the bit (the emulator's noise is seeded). Hold
and soft start toward the first request run in bursts of up to ``LOCKSTEP_BURST_CYCLES`` cycles
per loop cycle (the target stands still meanwhile); after a fault or a stale target one cycle
per loop cycle; nothing runs before the first request. A request sim_node re-sends
(``resend_s``) gets the same answer again. Every bridge and emulator check runs, on the bench's
clock (limits, soft start, feedback/heartbeat/command watchdogs, CRC and alive counters,
pairing, fault latch -> SAFE_STOP); the stale-target watchdog (``target_timeout_s``), the
pairing check and the fault exit stay on wall time. A real bench keeps wall time: ``lockstep``
without ``emulator.enabled`` is refused (exit 2).

``trace.path`` (e.g. ``run/bench_can.log``) records every CAN frame of the run
(:mod:`panto_ros.bench.trace`).

Parameters: every key of ``damper_bridge_node`` in ``config/bench.yaml`` (``can.interface``,
``can.channel``, ``can.bitrate``, ``limits.*``, ``watchdog.*``, ``compensation.*``, ...), and
``emulator.enabled`` + ``emulator.<key>`` to run the bench emulator inside this process on a
python-can ``virtual`` channel (a virtual bus does not cross processes).
"""
from __future__ import annotations

import math
import sys
import threading
import time
from typing import Any, Sequence

from panto_ros.bench.bridge import BRIDGE_SCHEMA, BridgeFault, BridgeState, BenchBridge
from panto_ros.bench.pairing import WriterPairing
from panto_ros.bench.emulator import EMULATOR_SCHEMA, BenchEmulator
from panto_ros.bench.launch import EMULATOR_PREFIX, split_node_parameters
from panto_ros.bench.params import Spec, unflatten
from panto_ros.errors import BenchOperationError, BenchTimeoutError, ParameterError
from panto_ros.middleware import create_node, run_main, set_stamp, topics
from panto_ros.nodes.common import diagnostic, header_ns, wrench_z
from panto_ros.security import RejectionLog
from panto_ros.sim.realtime import PeriodicLoop

NODE_PARAMETERS = {
    'target_timeout_s': 0.05,      # no kinematics for this long while active -> deactivate [s]
    'status_rate_hz': 10.0,        # bench status, temperature, fault, delay topics [Hz]
    'auto_activate': True,         # activate (soft start) on the first target
    'fault_exit_s': 1.0,           # exit (code 3) this long after a latched fault; < 0: never [s]
    'lockstep': False,             # emulated bench only: one cycle per kinematics request (below)
}
#: Exit code of the node after a latched bench fault.
FAULT_EXIT_CODE = 3
#: Cycles between two checks of the kinematics writers (0.1 s at 1 kHz).
PAIRING_CHECK_CYCLES = 100
#: Lockstep bench: at most this many cycles of hold / soft start per loop cycle.
LOCKSTEP_BURST_CYCLES = 50
#: Lockstep bench: how long one side waits for the other's frames [s] (a virtual bus in this
#: process delivers within microseconds; a stall beyond this shows as the bridge's watchdogs).
LOCKSTEP_RX_TIMEOUT_S = 0.5


def declared_parameters() -> dict[str, Any]:
    """Every parameter of the node with its default (bridge, emulator.*, node keys)."""
    params: dict[str, Any] = {k: s.default for k, s in BRIDGE_SCHEMA.items() if isinstance(s, Spec)}
    params[f'{EMULATOR_PREFIX}enabled'] = False
    params.update({EMULATOR_PREFIX + k: s.default for k, s in EMULATOR_SCHEMA.items()
                   if isinstance(s, Spec)})
    params.update(NODE_PARAMETERS)
    return params


def body(args: Sequence[str] | None) -> int:
    # secured: Cyclone's discovery trace says whom DDS Security refused (reported on the status)
    rejections = RejectionLog.for_this_process()
    node = create_node('damper_bridge_node', args=args, parameters=declared_parameters())
    emu = bridge = loop = None
    stop = threading.Event()
    try:
        declared = declared_parameters()
        flat = {k: v for k, v in node.parameters.items() if k in declared and k not in NODE_PARAMETERS}
        bridge_p, emu_p = split_node_parameters(flat)
        if emu_p is not None:
            # The in-process emulator is stepped by this node's loop right after each bridge
            # cycle (command -> emulator step -> feedback), like the lock-step test rig: one
            # thread fewer competing for the interpreter, and a bench that answers every cycle.
            emu = BenchEmulator(unflatten(emu_p))
            node.logger.info(f'bench emulator running in-process on {emu_p.get("can.interface")}/'
                             f'{emu_p.get("can.channel")}')
        lockstep = bool(node.get_parameter('lockstep'))
        if lockstep and emu_p is None:
            raise ParameterError('lockstep', True, 'needs the in-process bench emulator '
                                 '(emulator.enabled: true): a real bench keeps wall time')
        bridge = BenchBridge(unflatten(bridge_p))
        period = float(bridge_p['cycle_period_s'])
        target_timeout = float(node.get_parameter('target_timeout_s'))
        auto = bool(node.get_parameter('auto_activate'))

        W = node.msg_type(topics.DAMPER_FORCE.type)
        pubs = {t.name: node.create_publisher(t.type, t.name, qos=t.qos) for t in (
            topics.DAMPER_FORCE, topics.BENCH_STATUS, topics.BENCH_TEMPERATURE, topics.BENCH_FAULT,
            topics.BENCH_DELAY)}
        lock = threading.Lock()
        target = {'x': None, 'x_dot': 0.0, 'stamp': 0, 'wall': 0.0}
        pairing = WriterPairing(str(bridge_p.get('pairing.writer_id', '')))
        pairing_on = bool(bridge_p.get('pairing.enabled', True))
        kin_sub: list[Any] = []
        # sim_node's last state; ``ended``: its writer left after DONE (unpaired), so the stale
        # target that follows is the normal end even though the state was cleared for the next run
        sim = {'state': '', 'fault_t': None, 'ended': False}
        exit_code = [0]

        def on_kinematics(msg: Any, info: Any) -> None:
            if pairing_on:
                wid = info.publisher_id
                if wid and wid == pairing.paired:     # the 1 kHz path: no graph query
                    pairing.accepted += 1
                elif not pairing.accept(wid, kin_sub[0].publisher_ids() if kin_sub else None):
                    return
            try:
                i = list(msg.name).index('x')
                x, xd = float(msg.position[i]), float(msg.velocity[i])
            except (ValueError, IndexError):
                node.logger.error("damper kinematics without an 'x' joint: ignored")
                return
            with lock:
                target.update(x=x, x_dot=xd, stamp=header_ns(msg), wall=time.perf_counter())
            sim['ended'] = False                      # a (next) run's kinematics

        def on_estop(msg: Any) -> None:
            if msg.data:
                bridge.trigger_estop()
                node.logger.error('e-stop requested on /panto/estop')

        # the bench loop waits for its target itself between cycles (no hand-off from the
        # spinning thread); the e-stop and the status timer stay on the main thread
        def on_sim_status(msg: Any) -> None:
            for st in msg.status:
                for kv in st.values:
                    if kv.key == 'state':
                        sim['state'] = kv.value

        loop_inputs = node.create_thread_executor()
        kin_sub.append(node.create_subscription(
            topics.DAMPER_KINEMATICS.type, topics.DAMPER_KINEMATICS.name, on_kinematics,
            qos=topics.DAMPER_KINEMATICS.qos, executor=loop_inputs, with_info=True))
        node.create_subscription(topics.ESTOP.type, topics.ESTOP.name, on_estop, qos=topics.ESTOP.qos)
        node.create_subscription(topics.SIM_STATUS.type, topics.SIM_STATUS.name, on_sim_status,
                                 qos=topics.SIM_STATUS.qos)
        t0 = time.perf_counter()
        last_fault = ['']

        k_emu = [None]

        def tick(k: int) -> bool:
            if lockstep:
                return lockstep_tick(k)
            ok = cycle(k)
            if emu is not None:
                emu.wait_for_rx(bridge.tx_frame_count, 0.002)
                # the emulated bench keeps wall time like a real one: when the loop skipped
                # deadlines (an overloaded host), it advances over the skipped periods too --
                # stepped once per tick, its heartbeat fell 5x behind and latched
                # heartbeat_timeout at load 18 on 2 cores
                steps = 1 if k_emu[0] is None else max(1, min(k - k_emu[0], 50))
                k_emu[0] = k
                emu.step(period * steps)
                bridge.wait_for_rx(emu.tx_frame_count, 0.002)
            return ok

        stale_latched = [False]

        def supervise_graph(k: int, t: float) -> bool:
            """Pairing check and fault exit; ``False`` stops the loop."""
            if pairing_on and k % PAIRING_CHECK_CYCLES == 0:
                matched = kin_sub[0].publisher_ids()
                if sim['state'] == 'DONE' and pairing.release(matched):
                    node.logger.info('kinematics writer of the finished run left: unpaired')
                    sim.update(state='', ended=True)
                pairing.check_graph(matched)
            if pairing.fault and BridgeFault.ROGUE_WRITER.value not in bridge.faults:
                bridge.report_fault(BridgeFault.ROGUE_WRITER, pairing.fault)
            if bridge.faults and fault_exit_s >= 0.0:
                if sim['fault_t'] is None:
                    sim['fault_t'] = t
                elif t - sim['fault_t'] >= fault_exit_s:
                    detail = bridge.status().get('fault_detail', {})
                    node.logger.fatal(f'bench fault latched {fault_exit_s:g} s ago, SAFE_STOP held; '
                                      f'exiting: {detail}')
                    exit_code[0] = FAULT_EXIT_CODE
                    return False
            return True

        fault_exit_s = float(node.get_parameter('fault_exit_s'))

        # lockstep: cycles run on the bench's clock; the last answer (stamp, message), and the
        # stamp and arrival of the request it answered
        answer: dict[str, Any] = {'stamp': None, 'msg': None}
        bench_clock = {'k': 0, 'stamp': None, 'wall': 0.0}

        def lockstep_tick(k: int) -> bool:
            with lock:
                x, stamp, wall = target['x'], target['stamp'], target['wall']
            answered = not bridge.faults and (x is None or (
                bridge.state is BridgeState.ACTIVE and stamp == bench_clock['stamp']
                and time.perf_counter() - wall <= target_timeout))
            if answered:            # nothing new to answer: the bench's clock stands still
                if not supervise_graph(k, time.perf_counter() - t0):
                    node.request_shutdown()
                    return False
                if x is not None and wall != bench_clock['wall']:    # a re-sent request
                    pubs[topics.DAMPER_FORCE.name].publish(answer['msg'])
                    bench_clock['wall'] = wall
                return not stop.is_set()
            # hold and soft start toward the first request run in bursts: the bench's clock
            # need not wait for the wall's (the target stands still meanwhile)
            for i in range(LOCKSTEP_BURST_CYCLES):
                ok = cycle(k, bench_clock['k'] * period, supervise=i == 0)
                # in-process virtual bus: the frames arrive unless the host stalls the rx thread
                emu.wait_for_rx(bridge.tx_frame_count, LOCKSTEP_RX_TIMEOUT_S)
                emu.step(period)
                bridge.wait_for_rx(emu.tx_frame_count, LOCKSTEP_RX_TIMEOUT_S)
                bench_clock['k'] += 1
                if answer['stamp'] == stamp and bridge.state is BridgeState.ACTIVE:
                    bench_clock.update(stamp=stamp, wall=wall)
                    break
                if (not ok or bridge.faults or stale_latched[0] or bridge.state is
                        BridgeState.ACTIVE or time.perf_counter() - wall > target_timeout):
                    break
            return ok

        def cycle(k: int, bench_t: float | None = None, supervise: bool = True) -> bool:
            """One bridge cycle at wall time, or at ``bench_t`` [s] of the bench's clock;
            ``supervise``: the graph checks of :func:`supervise_graph` first."""
            t = time.perf_counter() - t0
            if bench_t is not None:
                t_wall, t = t, bench_t
            else:
                t_wall = t
            if supervise and not supervise_graph(k, t_wall):
                bridge.update(t, bridge.force.stroke_m if bridge.force else 0.0, 0.0)
                node.request_shutdown()
                return False
            with lock:
                x, xd, stamp, wall = target['x'], target['x_dot'], target['stamp'], target['wall']
            if x is None:                       # no target yet: hold where the bench is
                f = bridge.force
                bridge.update(t, f.stroke_m if f is not None else 0.0, 0.0)
                return not stop.is_set()
            stale = time.perf_counter() - wall > target_timeout
            if not stale:
                stale_latched[0] = False
            if bridge.state is BridgeState.INACTIVE and auto and not bridge.faults and not stale_latched[0]:
                try:
                    bridge.activate(t)
                except (BenchTimeoutError, BenchOperationError) as err:
                    if k % 1000 == 0:
                        node.logger.warning(f'bench not ready to activate: {err}')
            if stale and bridge.state in (BridgeState.RAMP, BridgeState.ACTIVE) and stamp:
                if sim['state'] == 'DONE' or sim['ended']:
                    node.logger.info('simulation finished (sim_node DONE): bench deactivated '
                                     '(controlled stop)')
                elif kin_sub and kin_sub[0].matched_count() == 0:
                    node.logger.warning(f'kinematics writer left after its last message (sim state '
                                        f'{sim["state"] or "unknown"}): bench deactivated')
                else:
                    node.logger.error(f'no damper kinematics for {target_timeout * 1e3:.0f} ms '
                                      f'while the simulation runs: deactivating')
                bridge.deactivate()
                stale_latched[0] = True       # re-activate only on fresh kinematics
            bridge.update(t, x, 0.0 if stale else xd)
            f = bridge.force
            if bridge.state is BridgeState.ACTIVE and f is not None and f.valid:
                msg = wrench_z(W, stamp, f.force_n, frame_id='bench')
                pubs[topics.DAMPER_FORCE.name].publish(msg)
                answer.update(stamp=stamp, msg=msg)
            return not stop.is_set()

        loop = PeriodicLoop(period, tick, name='bench-1kHz', idle=loop_inputs.spin_once).start()

        def publish_status() -> None:
            st = bridge.status()
            now_ns = time.time_ns()
            faults = ', '.join(st.get('faults') or [])
            level = 2 if faults else (0 if st['state'] == BridgeState.ACTIVE.value else 1)
            flat_status = {k: v for k, v in st.items() if not isinstance(v, (dict, list))}
            flat_status.update({f'can.{k}': v for k, v in (st.get('can') or {}).items()})
            flat_status.update({f'fault.{k}': v for k, v in (st.get('fault_detail') or {}).items()})
            flat_status.update(pairing.status())
            if rejections is not None:
                for guid, why in rejections.poll():
                    node.logger.warning(f'DDS Security refused participant {guid} ({why})')
                flat_status.update(rejections.status())
            pubs[topics.BENCH_STATUS.name].publish(diagnostic(
                node, now_ns, 'panto/bench', level, faults or st['state'], flat_status))
            Temp = node.msg_type(topics.BENCH_TEMPERATURE.type)
            tm = Temp()
            set_stamp(tm.header.stamp, now_ns)
            tm.temperature = float(st.get('oil_temperature_c', math.nan) or math.nan)
            tm.variance = 0.0
            pubs[topics.BENCH_TEMPERATURE.name].publish(tm)
            S = node.msg_type(topics.BENCH_FAULT.type)
            sm = S()
            sm.data = faults
            pubs[topics.BENCH_FAULT.name].publish(sm)
            if faults != last_fault[0]:
                (node.logger.error if faults else node.logger.info)(f'bench faults: {faults or "cleared"}')
                last_fault[0] = faults
            D = node.msg_type(topics.BENCH_DELAY.type)
            dm = D()
            dm.data = float(st['delay_s']) if st.get('delay_valid') else math.nan
            pubs[topics.BENCH_DELAY.name].publish(dm)
            if loop.error is not None:
                node.logger.fatal(f'bench loop stopped: {loop.error!r}')
                node.request_shutdown()

        node.create_timer(1.0 / float(node.get_parameter('status_rate_hz')), publish_status)
        node.logger.info(f'damper_bridge_node ready on {bridge_p["can.interface"]}/{bridge_p["can.channel"]}')
        node.spin()                     # (the loop's start froze the start-up objects)
        if loop.error is not None:
            raise loop.error
    finally:
        stop.set()
        if loop is not None:
            loop.stop()
            loop.join(2.0)
        if bridge is not None:
            try:
                bridge.deactivate()
            finally:
                bridge.close()
        if emu is not None:
            emu.close()
        node.shutdown()
        if rejections is not None:
            rejections.close()
    return exit_code[0]


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``damper_bridge_node``."""
    return run_main(body, args, name='damper_bridge_node')


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
