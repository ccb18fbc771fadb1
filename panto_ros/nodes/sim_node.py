"""sim_node: framework and pan-head dynamics at 1 kHz, damper and catenary on topics.

Publishes, per step n at sim time t_n (stamps are sim time): ``/clock``, the damper kinematics
the damper needs (``/panto/damper/kinematics``), and the outputs of the step
(``/panto/framework/state``, ``/panto/head/state``, ``/panto/contact/force``); at 10 Hz
``/panto/sim/status`` (and at 1 Hz ``/panto/sim/timing`` in realtime mode). Subscribes
``/panto/damper/force`` (from damper_node or damper_bridge_node: the same topic and type) and
``/panto/catenary/stiffness``.

Loop modes (parameter ``mode``):

``lockstep`` (deterministic)
    Step n is taken only when F_d and k_c stamped t_n have arrived; the result equals the
    embedded runner's (the same :class:`~panto_ros.sim.stepper.CoupledStepper`). A request that
    gets no answer within ``resend_s`` is sent again (the damper answers a repeated stamp from
    its cache). The first step waits up to ``start_timeout_s`` for its answer (a bench bridge
    answers only once ACTIVE, after its soft start), later ones ``lockstep_timeout_s``.
``realtime``
    A dedicated thread steps at 1 kHz of wall time with absolute deadlines, using the latest
    F_d and k_c; it counts overruns, measures the sim -> damper -> sim round trip and publishes
    timing diagnostics. Between ticks it waits for F_d and k_c itself (a
    :class:`~panto_ros.middleware.base.ThreadExecutor`), so an answer wakes it directly.

Safe state: when the damper force stops arriving for ``lockstep_timeout_s`` (lockstep, default
1.0 s) or ``realtime_timeout_s`` (realtime, default 0.02 s = 20 cycles), sim_node freezes the
simulation, publishes the frozen kinematics with zero velocity (a hold command for a bench) at
10 Hz, sets ``/panto/sim/status`` to ERROR with the reason and logs it once. It stays in that
state until shut down. A node started with a bad parameter exits with code 2 and a message
that names the parameter. Exit codes: 0 done, 2 bad parameter, 3 ended in the safe state.
"""
from __future__ import annotations

import json
import math
import os
import sys
import threading
import time
from typing import Any, Callable, Sequence

from panto_ros.errors import ModelError, ParameterError
from panto_ros.middleware import create_node, run_main, topics
from panto_ros.middleware.cdr import (ClockEncoder, JointStateEncoder, WrenchStampedEncoder,
                                      decode_wrench_stamped)
from panto_ros.nodes.common import (MODEL_PARAMETERS, JointInput, diagnostic, model_params,
                                    speed_or_none, stamp_ns)
from panto_ros.nodes.recorder_link import RecorderLink
from panto_ros.sim.realtime import InputWatchdog, PeriodicLoop
from panto_ros.sim.scenarios import build
from panto_ros.sim.stepper import CoupledStepper

MODES = ('lockstep', 'realtime')

PARAMETERS = dict(MODEL_PARAMETERS)
PARAMETERS.update({
    'mode': 'lockstep',            # lockstep | realtime
    'duration': -1.0,              # simulated time [s]; negative = the scenario's; 0 = until stopped
    'rate_hz': 1000.0,             # step rate [Hz] (the paper's 1 ms)
    'method': 'ode3',              # ode3 | rk4 | euler
    'lockstep_timeout_s': 1.0,     # no damper force for this long in lockstep -> safe state [s]
    'realtime_timeout_s': 0.02,    # ... in realtime mode [s]
    'spin_s': 3e-4,                # realtime: busy-wait before each deadline [s] (calibrated to this VM's
                                   # sleep overshoot, 78-145 us median; on one vCPU 0.1 ms and 0
                                   # measured worse: more halts of the vCPU, more steal)
    'resend_s': 0.05,              # lockstep: re-send an unanswered request after [s]
    'start_timeout_s': 30.0,       # wait this long for the damper and catenary to appear [s]
    'wait_for_subscribers': 0,     # N recorders: matched on every topic first (nodes/recorder_link.py)
    'wait_for_view': False,        # a live viewer (panto view) matched on the contact force first
    'publish_clock': True,         # sim_node owns sim time
    'timing_log': '',              # realtime: write timing samples as JSON here at exit
    'exit_when_done': True,        # leave after `duration`
    'safe_hold_s': 0.0,            # in the safe state: exit (code 3) after this long; 0 = stay until stopped
    'progress_file': '',           # write "t duration state" here at 2 Hz (panto launch's progress)
})


PROGRESS_PERIOD_S = 0.5
"""Period of the progress file [s] (2 Hz; written from the main thread, never the loop thread)."""
STATUS_PERIOD_S = 0.1
"""Period of /panto/sim/status [s] (10 Hz; a change to SAFE_STATE is published at once)."""
RTT_CAPACITY = 120_000
"""Round-trip samples kept [-] (2 min at 1 kHz; the oldest tenth is dropped beyond)."""
TIMING_PERIOD_S = 1.0
"""Period of /panto/sim/timing [s] (1 Hz, the ROS diagnostics convention; a 1 s window)."""


class SimState:
    """States of the node, reported on /panto/sim/status."""

    STARTING, RUNNING, DONE, SAFE = 'STARTING', 'RUNNING', 'DONE', 'SAFE_STATE'


def body(args: Sequence[str] | None) -> int:
    node = create_node('sim_node', args=args, parameters=PARAMETERS)
    try:
        return _run(node)
    finally:
        node.shutdown()


def _run(node: Any) -> int:
    mode = node.get_parameter('mode')
    if mode not in MODES:
        raise ParameterError('mode', mode, f'valid modes: {", ".join(MODES)}')
    rate = float(node.get_parameter('rate_hz'))
    if not (math.isfinite(rate) and 1.0 <= rate <= 20000.0):
        raise ParameterError('rate_hz', rate, 'must be within 1..20000 Hz')
    h = 1.0 / rate
    spin = float(node.get_parameter('spin_s'))
    if not (math.isfinite(spin) and 0.0 <= spin < h):
        raise ParameterError('spin_s', spin, f'must be within [0, period = {h:g} s)')
    params = model_params(node)
    duration = float(node.get_parameter('duration'))
    setup = build(node.get_parameter('scenario'), params, speed_kmh=speed_or_none(node),
                  duration=None if duration < 0 else (duration or 1e9))
    try:
        stepper = CoupledStepper(setup.model, setup.y0, h=h, method=node.get_parameter('method'))
    except ValueError as err:
        raise ParameterError('method', node.get_parameter('method'), str(err)) from None
    n_steps = int(round(setup.duration / h))

    pubs = {t.name: node.create_publisher(t.type, t.name, qos=t.qos) for t in (
        topics.DAMPER_KINEMATICS, topics.FRAMEWORK_STATE, topics.HEAD_STATE, topics.CONTACT_FORCE,
        topics.SIM_STATUS, topics.SIM_TIMING, topics.CLOCK)}
    publish_clock = bool(node.get_parameter('publish_clock'))
    # the 1 kHz messages as fixed-layout CDR (middleware/cdr.py): one struct.pack each instead of
    # building a message object (44 us of CPU a publish on rclpy, measured; ~8 us as bytes)
    enc = {'kinematics': JointStateEncoder(['s', 'x'], 2, 2),
           'framework': JointStateEncoder(['alpha', 'y_e'], 2, 2, 2),
           'head': JointStateEncoder(['y_h'], 1, 1, 1),
           'contact': WrenchStampedEncoder('collector'), 'clock': ClockEncoder()}

    forces: dict[int, float] = {}
    stiffness: dict[int, float] = {}
    latest = {'F_d': None, 'k_c': None, 'F_wall': 0.0, 'request_ns': -1}
    sent_wall: dict[int, float] = {}
    rtt: list[float] = []
    lock = threading.Lock()

    keep_history = mode == 'lockstep'       # realtime uses only the latest samples

    # the inputs are taken as bytes and read with cdr.decode_* (5-6 us; rclpy's message
    # conversion cost 36-53 us per message here, on the round trip's critical path)
    def on_force(data: bytes) -> None:
        now = time.perf_counter()
        try:
            msg = decode_wrench_stamped(data)
        except ValueError as err:
            node.logger.error(f'damper force: {err}: ignored')
            return
        t_ns, F = msg.stamp_ns, msg.force[2]
        with lock:
            if keep_history:
                forces[t_ns] = F
            latest['F_d'] = F
            latest['F_wall'] = now
            w = sent_wall.pop(t_ns, None)
            if w is not None:
                if len(rtt) >= RTT_CAPACITY:
                    del rtt[: RTT_CAPACITY // 10]
                rtt.append(now - w)

    catenary = JointInput(node.logger, 'catenary stiffness', 'k_c', ('position',))

    def on_stiffness(data: bytes) -> None:
        got = catenary.read(data)
        if got is None:
            return
        t_ns, (k,) = got
        with lock:
            if keep_history:
                stiffness[t_ns] = k
            latest['k_c'] = k

    # realtime: the loop thread waits for its inputs itself (an answer wakes it directly, with
    # no hand-off from the spinning thread); lockstep: the main thread spins for them
    inputs = node.create_thread_executor() if mode == 'realtime' else None
    node.create_subscription(topics.DAMPER_FORCE.type, topics.DAMPER_FORCE.name, on_force,
                             qos=topics.DAMPER_FORCE.qos, executor=inputs, raw=True)
    node.create_subscription(topics.CATENARY_STIFFNESS.type, topics.CATENARY_STIFFNESS.name,
                             on_stiffness, qos=topics.CATENARY_STIFFNESS.qos, executor=inputs,
                             raw=True)

    status = {'state': SimState.STARTING, 'reason': '', 'fault_t': math.nan}
    progress = _ProgressFile(str(node.get_parameter('progress_file')), setup.duration)

    def publish_clock_at(t_ns: int) -> None:
        if publish_clock:
            pubs[topics.CLOCK.name].publish_cdr(enc['clock'].encode(t_ns))

    def publish_request(t: float, frozen: bool = False, clock: bool = True) -> int:
        """Damper kinematics for sim time t (the damper's input for the next step), then the
        clock (which the catenary answers) unless ``clock`` is False; returns t's stamp [ns]."""
        t_ns = stamp_ns(t)
        s, s_dot, x, x_dot = stepper.damper_kinematics()
        if frozen:
            s_dot = x_dot = 0.0
        data = enc['kinematics'].encode(t_ns, (s, x), (s_dot, x_dot))
        with lock:
            latest['request_ns'] = t_ns
            sent_wall[t_ns] = time.perf_counter()
            if len(sent_wall) > 4096:
                for key in sorted(sent_wall)[:2048]:
                    del sent_wall[key]
        pubs[topics.DAMPER_KINEMATICS.name].publish_cdr(data)
        if clock:
            publish_clock_at(t_ns)
        return t_ns

    def answered() -> bool:
        """Whether the damper answered the latest request (its send time was taken)."""
        return latest['request_ns'] not in sent_wall

    def publish_outputs(row: tuple) -> None:
        (t, alpha, w, a, y_e, v_e, a_e, y_h, v_h, a_h, F_c, F_d, k_c, s, s_dot) = row
        t_ns = stamp_ns(t)
        pubs[topics.FRAMEWORK_STATE.name].publish_cdr(
            enc['framework'].encode(t_ns, (alpha, y_e), (w, v_e), (a, a_e)))
        pubs[topics.HEAD_STATE.name].publish_cdr(enc['head'].encode(t_ns, (y_h,), (v_h,), (a_h,)))
        pubs[topics.CONTACT_FORCE.name].publish_cdr(enc['contact'].encode(t_ns, F_c))

    def publish_status() -> None:
        level = 2 if status['state'] == SimState.SAFE else 0
        msg = status['reason'] or status['state']
        pubs[topics.SIM_STATUS.name].publish(diagnostic(
            node, stamp_ns(stepper.t), 'panto/sim', level, msg,
            {'state': status['state'], 'mode': mode, 'scenario': setup.scenario.name,
             'case': params.damper.case, 'step': stepper.n, 't': stepper.t,
             'fault_t': status['fault_t'], **recorder.status_values()}))

    def enter_safe_state(reason: str) -> None:
        if status['state'] == SimState.SAFE:
            return
        status.update(state=SimState.SAFE, reason=reason, fault_t=stepper.t)
        node.logger.error(f'SAFE STATE at t = {stepper.t:.3f} s: {reason}; simulation frozen, '
                          'holding the damper at its last position')
        publish_status()

    # -- start-up: wait for the damper, the catenary and (optionally) the recorder -----------
    # the recorder (wait_for_subscribers = N): matched on every topic; back-pressure, losses
    recorder = RecorderLink(node, int(node.get_parameter('wait_for_subscribers')))
    # the live viewer (wait_for_view, set by view:=true / --view): its readers on the contact force
    # beside the recorders'. It starts in ~2.5 s (its imports, niced): a 2 s lockstep run was over
    # before it had matched and it showed nothing (seen in the real-ROS test under load)
    viewers = 1 if node.get_parameter('wait_for_view') else 0

    def peers_ready() -> bool:
        return (pubs[topics.DAMPER_KINEMATICS.name].matched_count() >= 1
                and (not publish_clock or pubs[topics.CLOCK.name].matched_count() >= 1)
                and recorder.ready(pubs, publish_clock)
                and pubs[topics.CONTACT_FORCE.name].matched_count() >= recorder.readers + viewers)

    if not node.wait_for(peers_ready, float(node.get_parameter('start_timeout_s'))):
        if not node.ok():
            node.logger.info('sim_node stopped before its peers matched')
            return 0
        raise ModelError('start-up: no damper/catenary (or recorder, or viewer) matched within '
                         'start_timeout_s')
    node.logger.info(f'sim_node running: {setup.scenario.name}, case {params.damper.case}, {mode}, '
                     f'{rate:g} Hz, {setup.duration:g} s')
    status['state'] = SimState.RUNNING
    publish_status()

    if mode == 'lockstep':
        status_timer = node.create_timer(STATUS_PERIOD_S, publish_status)
        progress_timer = node.create_timer(PROGRESS_PERIOD_S,
                                           lambda: progress.write(stepper.t, status['state']))
        _lockstep(node, stepper, n_steps, forces, stiffness, latest, lock, publish_request,
                  publish_outputs, enter_safe_state, status, recorder, h)
        progress_timer.cancel()
    else:
        # the loop thread publishes status itself while it runs: no Python work in the main
        # thread competes with it for the GIL (see _realtime)
        _realtime(node, inputs, stepper, n_steps, h, latest, lock, rtt, answered, publish_request,
                  publish_clock_at, publish_outputs, publish_status, enter_safe_state, pubs,
                  progress)
        status_timer = node.create_timer(STATUS_PERIOD_S, publish_status)
    progress.write(stepper.t, status['state'])
    if status['state'] == SimState.SAFE:
        hold = node.create_timer(0.1, lambda: publish_request(stepper.t, frozen=True))
        hold_s = float(node.get_parameter('safe_hold_s'))
        if hold_s > 0:
            t_end = time.monotonic() + hold_s
            while node.ok() and time.monotonic() < t_end:
                node.spin_once(0.05)
        else:
            node.spin()
        hold.cancel()
        status_timer.cancel()
        return 3
    if mode == 'lockstep':       # the recorder has every step before sim_node leaves
        recorder.wait_caught_up(node, latest['request_ns'], h, lead_steps=0)
    status['state'] = SimState.DONE
    publish_status()
    progress.write(stepper.t, status['state'])
    lost = recorder.status_values().get('recorder_lost_steps')
    node.logger.info(f'sim_node done: {stepper.n} steps, t = {stepper.t:.3f} s'
                     + (f'; recorder lost {lost} step(s)' if lost is not None else ''))
    # let reliable writers deliver the last samples before the process leaves
    for pub in pubs.values():
        pub.wait_for_acked(2.0)
    if not node.get_parameter('exit_when_done'):
        node.spin()
    status_timer.cancel()
    return 0


def _lockstep(node, stepper, n_steps, forces, stiffness, latest, lock, publish_request,
              publish_outputs, enter_safe_state, status, recorder, h) -> None:
    step_timeout = float(node.get_parameter('lockstep_timeout_s'))
    # the first answer may take longer: a bench bridge answers only once ACTIVE, after its soft
    # start (2 s); until then the request is re-sent every resend_s, which keeps the bridge's
    # target fresh while it ramps
    timeout = float(node.get_parameter('start_timeout_s'))
    resend = float(node.get_parameter('resend_s'))
    n = 0
    t_ns = stamp_ns(stepper.t)
    publish_request(stepper.t)
    t_req = t_last = time.perf_counter()
    while node.ok() and n < n_steps:
        node.spin_once(0.0005)
        with lock:
            F_d = forces.pop(t_ns, None) if t_ns in forces and t_ns in stiffness else None
            k_c = stiffness.pop(t_ns) if F_d is not None else None
        if F_d is None:
            now = time.perf_counter()
            waited = now - t_last
            if waited > timeout:
                with lock:
                    missing = [name for name, d in (('damper force', forces), ('catenary stiffness', stiffness))
                               if t_ns not in d]
                enter_safe_state(f'no {" and ".join(missing)} for t = {t_ns * 1e-9:.3f} s '
                                 f'within {timeout:g} s' + (' of the start (start_timeout_s)'
                                                           if n == 0 else ''))
                return
            if now - t_req > resend:
                publish_request(stepper.t)
                t_req = now
            continue
        try:
            row = stepper.step(F_d, k_c)
        except ModelError as err:
            enter_safe_state(str(err))
            return
        publish_outputs(row)
        n += 1
        timeout = step_timeout
        # drop stale samples of earlier steps (re-sent answers)
        with lock:
            for d in (forces, stiffness):
                for key in [k for k in d if k <= t_ns]:
                    del d[key]
        t_ns = stamp_ns(stepper.t)
        stalled = recorder.wait_caught_up(node, t_ns, h)    # back-pressure of the recorder
        if stalled:
            enter_safe_state(stalled)
            return
        if n < n_steps:
            publish_request(stepper.t)
        t_req = t_last = time.perf_counter()


def _realtime(node, inputs, stepper, n_steps, h, latest, lock, rtt, answered, publish_request,
              publish_clock_at, publish_outputs, publish_status, enter_safe_state, pubs,
              progress=None) -> None:
    """Run the wall-clock loop; return when done, stopped or faulted (then in the safe state).

    Everything periodic runs in the loop thread while it runs -- status (10 Hz) and timing
    (1 Hz) diagnostics included, in the slack after the damper's answer of that cycle arrived
    (or at the end of the period if it did not): the main thread only waits for the end, so no
    Python work there competes for the GIL with the loop (a 10 Hz timing diagnostic in the main
    thread was behind about a third of the round trips above the p99).

    A tick publishes only the damper's input; the step's ``/clock`` (which wakes the catenary)
    and its outputs wait in that slack too, so during the round trip the CPU is the damper's:
    with the graph on one CPU that cut the round trip p50 from 0.42 to 0.30 ms and p99 from 1.6
    to 1.0 ms (30 s runs, same host state). Every step's messages still leave before the next tick
    (the loop takes its inputs, and so runs this work, at least once before every tick).
    """
    timeout = float(node.get_parameter('realtime_timeout_s'))
    done = threading.Event()
    fault: list[str] = []
    # first inputs: wait for the first answers so the loop does not start blind (re-sending the
    # request: a sample written while discovery completes can be lost; a bench bridge answers
    # only once its soft start has ended)
    t_end = time.monotonic() + float(node.get_parameter('start_timeout_s'))
    while latest['F_d'] is None or latest['k_c'] is None:
        if not node.ok():
            return                  # stopped (SIGINT/SIGTERM) before the loop started
        if time.monotonic() > t_end:
            enter_safe_state('no damper force / catenary stiffness before the realtime start')
            return
        publish_request(stepper.t)
        t_retry = time.monotonic() + 0.05
        while time.monotonic() < t_retry and (latest['F_d'] is None or latest['k_c'] is None):
            inputs.spin_once(0.01)
            node.spin_once(0.0)

    status_every = max(1, int(round(STATUS_PERIOD_S / h)))
    timing_every = max(1, int(round(TIMING_PERIOD_S / h)))
    due: list[Callable[[], None]] = []

    # counted from the loop's first request, not from the start-up answer above (InputWatchdog)
    watchdog = InputWatchdog(timeout)

    def tick(k: int) -> bool:
        with lock:
            F_d, k_c, F_wall = latest['F_d'], latest['k_c'], latest['F_wall']
        if watchdog.stale(time.perf_counter(), F_wall):
            fault.append(f'damper force stale for more than {timeout * 1e3:.0f} ms')
            done.set()
            return False
        try:
            row = stepper.step(F_d, k_c)
        except ModelError as err:
            fault.append(str(err))
            done.set()
            return False
        if stepper.n >= n_steps:
            publish_outputs(row)
            done.set()
            return False
        # the damper's input now; the clock and the outputs after its answer (see above)
        t_ns = publish_request(stepper.t, clock=False)
        due.append(lambda: (publish_clock_at(t_ns), publish_outputs(row)))
        if k % status_every == 0:
            due.append(publish_status)
        if k % timing_every == 0:
            due.append(publish_timing)
        return True

    # running estimate of the slack work's duration [s]: EWMA with weight 0.2 on the newest
    # (chosen, not calibrated: it follows a change within ~5 cycles), capped at h/2 so that a
    # stalled cycle cannot make the loop give up waiting for the answer altogether
    due_cost = [0.0]

    def run_due() -> None:
        t0 = time.perf_counter()
        for job in due:
            job()
        due.clear()
        due_cost[0] = min(0.5 * h, 0.8 * due_cost[0] + 0.2 * (time.perf_counter() - t0))

    def idle(timeout_s: float) -> None:
        # With work due, wait for the answer only until the work still fits before the spin
        # window: run at the start of the spin (the old rule), 4-5 publishes on rclpy (~0.2 ms)
        # pushed the next tick late (measured with sim_node alone on a CPU: period error p99
        # 0.64 ms).
        wait = max(0.0, timeout_s - due_cost[0]) if due else timeout_s
        t0 = time.perf_counter()
        inputs.spin_once(wait)
        if due and (timeout_s == 0.0 or answered()
                    or (wait < timeout_s and time.perf_counter() - t0 >= wait)):
            run_due()

    loop = PeriodicLoop(h, tick, idle=idle, spin_s=float(node.get_parameter('spin_s')))

    def publish_timing(window: int | None = timing_every) -> None:
        s = loop.stats.summary(h, last=window)
        with lock:
            r = sorted(rtt[-window:] if window else rtt)
        s['rtt_p50'] = r[len(r) // 2] if r else math.nan
        s['rtt_p99'] = r[min(len(r) - 1, int(0.99 * len(r)))] if r else math.nan
        pubs[topics.SIM_TIMING.name].publish(diagnostic(node, stamp_ns(stepper.t), 'panto/sim/timing',
                                                        1 if s['overruns'] else 0, 'loop timing', s))

    loop.start()
    next_progress = time.monotonic()
    while node.ok() and not done.is_set():
        # nothing of ours is left on the node's own executor in realtime mode: this waits (in C,
        # without the GIL) and serves only what the backend keeps there (rclpy: the parameter
        # services), so signals are seen within 50 ms and no Python work competes with the loop
        node.spin_once(0.05)
        if progress is not None and time.monotonic() >= next_progress:
            progress.write(stepper.t, 'RUNNING')     # one small pwrite at 2 Hz
            next_progress += PROGRESS_PERIOD_S
    loop.stop()
    loop.join(2.0)
    if not loop.running:
        run_due()               # stopped between a tick and its slack: that step's clock and outputs
    publish_timing(None)
    if loop.error is not None:
        fault.append(f'loop error: {loop.error!r}')
    path = node.get_parameter('timing_log')
    if path:
        with lock:
            samples = {'periods': loop.stats.periods, 'lateness': loop.stats.lateness, 'rtt': list(rtt),
                       'summary': loop.stats.summary(h)}
        with open(path, 'w', encoding='utf-8') as fh:
            json.dump(samples, fh)
    if fault:
        enter_safe_state(fault[0])


def _log_progress_error(path: str, err: OSError) -> None:
    import logging
    logging.getLogger('panto_ros.sim_node').warning('progress_file %r: %s (no progress)', path,
                                                    err.strerror or err)


class _ProgressFile:
    """``progress_file``: one line ``t duration state`` [s, s, -], rewritten in place (no-op if
    the path is empty). A reader may see a torn line and skips it; panto launch polls it."""

    def __init__(self, path: str, duration: float) -> None:
        self.fd = None
        self.duration = duration
        if path:
            try:
                self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            except OSError as err:
                _log_progress_error(path, err)

    def write(self, t: float, state: str) -> None:
        if self.fd is None:
            return
        line = f'{t:.3f} {self.duration:.6g} {state}\n'.ljust(48).encode()
        try:
            os.pwrite(self.fd, line, 0)
        except OSError:             # a progress display is not worth a run
            self.fd = None


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``sim_node``."""
    return run_main(body, args, name='sim_node')


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
