"""A damper-bench emulator that speaks the bench protocol (config/bench.dbc) on a CAN bus.

Model (one step of ``dt``, default 1 ms)::

    HOST_CMD --> [transport delay] --> [slew limit v_max] --> x_ref
                                                               |
            x_ref --> 2nd-order actuator (f_bw, zeta), exact ZOH --> x, xdot --> end stops
                                                                        |
                      "true" damper F(x, xdot, T)  <--  oil temperature T (first order)
                                   |
                      load cell: + noise, quantisation, saturation --> BENCH_FB1/FB2

State machine (``BenchState``)::

    INIT -> IDLE --(CmdMode ACTIVE, |CmdStroke - x| <= activation window)--> ACTIVE
    ACTIVE --(CmdMode IDLE)--> IDLE (controlled stop, no fault)
    ACTIVE/IDLE --(fault, watchdog, CmdMode SAFE_STOP)--> SAFE_STOP (controlled stop, hold)
    SAFE_STOP --(reset_cycles consecutive valid IDLE commands, no active cause)--> IDLE
    any --(HOST_ESTOP frame, local e-stop)--> ESTOP --(local reset_estop())--> SAFE_STOP

The command watchdog arms with the first valid command; afterwards no valid HOST_CMD for
``watchdog.command_timeout_s`` enters SAFE_STOP with ``FltCmdTimeout``.

Clocks: :meth:`BenchEmulator.step` advances the emulator's own simulation clock by ``dt`` and
is deterministic (given the frames received and the seeds), so tests run it in lock-step faster
than real time; :meth:`BenchEmulator.run` paces the same step to wall-clock deadlines for the
console program (:func:`main`).

Fault injection (for host tests; all off by default, seeded): ``inject.rx_drop_probability``
drops received HOST_CMD frames, ``inject.tx_*`` drop, corrupt the CRC of, or jump the alive
counter of transmitted BENCH_FB1/BENCH_FB2 frames.  Two injected faults on one identifier are
at least ``inject.spacing`` clean frames apart, so every one stays individually visible to the
receiver (the first ``inject.spacing`` frames of each identifier are clean).

Sensor and actuator faults the bench's own supervision does not see (``inject.*_after_s``,
seconds after the bench first went ACTIVE; negative = off), every frame still well-formed with
good counters and CRCs, so only the host's plausibility checks can catch them:
``stroke_freeze``: MeasStroke and MeasVelocity keep their last value; ``force_stuck``: MeasForce
keeps its last value (no noise); ``valve_stuck``: the servo valve stops following -- the
actuator reference holds where it is, so the bench's following-error monitor (reference vs
position) stays quiet while the commands move on.
"""
from __future__ import annotations

import argparse
from collections import deque
import logging
import math
import random
import signal
import threading
from typing import Any, Mapping, Sequence

from panto_ros.bench.canio import BusConfig, CanEndpoint, EndpointOwner, LoopStats, Throttle, run_periodic
from panto_ros.bench.codec import (
    FAULT_SIGNALS, PROTOCOL_VERSION, BenchCodec, BenchState, CmdMode, DecodedFrame, EstopReason,
    RxMonitor, TxCounters,
)
from panto_ros.bench.dampers import DamperLike, check_damper, damper_force, resolve_damper
from panto_ros.bench.params import CAN_SCHEMA, Spec, free, require, resolve, unflatten

_log = logging.getLogger(__name__)

#: Parameters of the ``bench_emulator`` node (dotted names, SI units).
EMULATOR_SCHEMA: dict[str, Spec | object] = {
    **CAN_SCHEMA,
    'step_period_s': Spec(0.001, lo=1e-4, hi=0.01, doc='s'),
    'actuator.bandwidth_hz': Spec(80.0, lo=1.0, hi=2000.0, doc='Hz, natural frequency'),
    'actuator.damping_ratio': Spec(0.7, lo=0.1, hi=5.0),
    'actuator.transport_delay_s': Spec(0.003, lo=0.0, hi=1.0, doc='s (up to 1 s: a broken '
                                                                 'link the host must refuse)'),
    'actuator.max_velocity_m_s': Spec(1.6, lo=0.0, hi=1.6, lo_open=True, doc='m/s'),
    'actuator.end_stop_m': Spec(0.070, lo=0.0, hi=0.08, lo_open=True, doc='m'),
    'actuator.initial_stroke_m': Spec(0.0, lo=-0.08, hi=0.08, doc='m'),
    'actuator.activation_window_m': Spec(0.001, lo=0.0, hi=0.01, lo_open=True, doc='m'),
    'actuator.safe_stop_decel_m_s2': Spec(20.0, lo=0.0, hi=1e4, lo_open=True, doc='m/s^2'),
    'actuator.estop_decel_m_s2': Spec(50.0, lo=0.0, hi=1e4, lo_open=True, doc='m/s^2'),
    'actuator.max_following_error_m': Spec(0.01, lo=0.0, hi=0.13, lo_open=True, doc='m'),
    'damper.backend': Spec('auto', choices=('auto', 'model', 'builtin')),
    'damper.model': Spec('simplified', doc='model name (project model or builtin)'),
    'damper.params': free(),
    'damper.params_file': Spec('', doc="project model parameter file; '' = pantograph.yaml"),
    'damper.case': Spec(0, lo=0, hi=100, doc='project model damper case; 0 = file default'),
    'damper.overrides': free(),
    'sensor.force_noise_std_n': Spec(5.0, lo=0.0, hi=1000.0, doc='N'),
    'sensor.force_resolution_n': Spec(0.5, lo=0.0, hi=100.0, doc='N'),
    'sensor.force_range_n': Spec(20000.0, lo=0.0, hi=20000.0, lo_open=True, doc='N'),
    'sensor.stroke_noise_std_m': Spec(0.0, lo=0.0, hi=1e-3, doc='m'),
    'sensor.stroke_resolution_m': Spec(1e-6, lo=0.0, hi=1e-3, doc='m'),
    'sensor.seed': Spec(1, kind=int),
    'thermal.ambient_c': Spec(20.0, lo=-40.0, hi=150.0, doc='degC'),
    'thermal.initial_c': Spec(20.0, lo=-40.0, hi=150.0, doc='degC'),
    'thermal.heat_capacity_j_k': Spec(2000.0, lo=0.0, hi=1e7, lo_open=True, doc='J/K'),
    'thermal.resistance_k_w': Spec(0.5, lo=0.0, hi=1e3, lo_open=True, doc='K/W'),
    'thermal.max_c': Spec(120.0, lo=-40.0, hi=150.0, doc='degC'),
    'limits.force_trip_n': Spec(19500.0, lo=0.0, hi=20000.0, lo_open=True, doc='N'),
    'watchdog.command_timeout_s': Spec(0.02, lo=0.0, hi=1.0, lo_open=True, doc='s'),
    'watchdog.max_counter_delta': Spec(3, lo=1, hi=14),
    'watchdog.max_invalid_commands': Spec(5, lo=1, hi=1000),
    'watchdog.reset_cycles': Spec(10, lo=1, hi=10000),
    'timing.fb2_period_s': Spec(0.01, lo=1e-4, hi=1.0, doc='s'),
    'timing.heartbeat_period_s': Spec(0.1, lo=1e-3, hi=10.0, doc='s'),
    'inject.rx_drop_probability': Spec(0.0, lo=0.0, hi=0.5),
    'inject.tx_drop_probability': Spec(0.0, lo=0.0, hi=0.5),
    'inject.tx_crc_error_probability': Spec(0.0, lo=0.0, hi=0.5),
    'inject.tx_counter_jump_probability': Spec(0.0, lo=0.0, hi=0.5),
    'inject.spacing': Spec(3, lo=1, hi=1000),
    'inject.stroke_freeze_after_s': Spec(-1.0, lo=-1.0, hi=1e6,
                                         doc='s after the first ACTIVE: stroke sensor freezes; <0 off'),
    'inject.force_stuck_after_s': Spec(-1.0, lo=-1.0, hi=1e6,
                                       doc='s after the first ACTIVE: load cell stuck; <0 off'),
    'inject.valve_stuck_after_s': Spec(-1.0, lo=-1.0, hi=1e6,
                                       doc='s after the first ACTIVE: valve stops following; <0 off'),
    'inject.seed': Spec(0, kind=int),
}

#: Builtin damper coefficients used when ``damper.params`` is empty.
DEFAULT_DAMPER_PARAMS: dict[str, dict[str, float]] = {
    'linear': {'damping_n_s_m': 9500.0},
    'bilinear': {'c_low_n_s_m': 8000.0, 'c_high_n_s_m': 2000.0, 'v_knee_m_s': 0.1},
}

#: Extra counter increment of an injected alive-counter jump (increment 8: beyond any
#: ``max_counter_delta`` <= 7 even with one frame lost before it).
COUNTER_JUMP = 7
#: BENCH_ESTOP frames sent on the transition into e-stop.
ESTOP_BURST = 3
#: Tolerance of time comparisons (float rounding of sums of steps) [s].
TIME_EPS_S = 1e-9
#: Over-temperature hysteresis [K].
TEMPERATURE_HYSTERESIS_K = 5.0

_LATCHED_BY_LOCAL_RESET = frozenset({'FltEstop'})
_SELF_CLEARING = frozenset({'FltOverTemperature'})


def _expm2(a11: float, a12: float, a21: float, a22: float) -> tuple[float, float, float, float]:
    """Matrix exponential of a 2x2 matrix (scaling and squaring, Taylor order 18)."""
    norm = max(abs(a11) + abs(a12), abs(a21) + abs(a22))
    squarings = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    scale = 2.0 ** -squarings
    b11, b12, b21, b22 = a11 * scale, a12 * scale, a21 * scale, a22 * scale
    r11, r12, r21, r22 = 1.0, 0.0, 0.0, 1.0
    t11, t12, t21, t22 = 1.0, 0.0, 0.0, 1.0
    for k in range(1, 19):
        t11, t12, t21, t22 = ((t11 * b11 + t12 * b21) / k, (t11 * b12 + t12 * b22) / k,
                              (t21 * b11 + t22 * b21) / k, (t21 * b12 + t22 * b22) / k)
        r11, r12, r21, r22 = r11 + t11, r12 + t12, r21 + t21, r22 + t22
    for _ in range(squarings):
        r11, r12, r21, r22 = (r11 * r11 + r12 * r21, r11 * r12 + r12 * r22,
                              r21 * r11 + r22 * r21, r21 * r12 + r22 * r22)
    return r11, r12, r21, r22


class SecondOrderActuator:
    """Position-controlled actuator ``x'' = w^2 (x_ref - x) - 2 zeta w x'``, exact ZOH steps.

    Parameters
    ----------
    bandwidth_hz : float
        Natural frequency ``w / 2 pi`` [Hz].
    damping_ratio : float
        ``zeta``.
    x0 : float
        Initial position [m].
    """

    def __init__(self, bandwidth_hz: float, damping_ratio: float, x0: float = 0.0) -> None:
        self.omega = 2.0 * math.pi * bandwidth_hz
        self.zeta = damping_ratio
        self.x = x0
        self.v = 0.0
        self._phi: dict[float, tuple[float, float, float, float]] = {}

    @property
    def group_delay_s(self) -> float:
        """Low-frequency delay of the actuator, ``2 zeta / w`` [s]."""
        return 2.0 * self.zeta / self.omega

    def step(self, x_ref: float, dt: float) -> None:
        """Advance by ``dt`` [s] with ``x_ref`` [m] held constant."""
        phi = self._phi.get(dt)
        if phi is None:
            w = self.omega
            phi = _expm2(0.0, dt, -w * w * dt, -2.0 * self.zeta * w * dt)
            self._phi[dt] = phi
        e = self.x - x_ref
        self.x = x_ref + phi[0] * e + phi[1] * self.v
        self.v = phi[2] * e + phi[3] * self.v


class BenchEmulator(EndpointOwner):
    """The emulated bench: protocol, state machine, actuator, damper, sensors, watchdog.

    Typical use::

        with BenchEmulator(params) as emu:   # opens the CAN bus
            emu.step()                        # deterministic: one step of step_period_s
            ...
        # or, real time: emu.run(stop_event)

    Parameters
    ----------
    params : mapping, optional
        ``bench_emulator`` parameters (see :data:`EMULATOR_SCHEMA`); if given, :meth:`configure`
        is called.
    damper : DamperLike, optional
        Use this damper object instead of ``damper.*`` parameters.
    """

    def __init__(self, params: Mapping[str, Any] | None = None, *,
                 damper: DamperLike | None = None) -> None:
        self._endpoint: CanEndpoint | None = None
        self._throttle = Throttle(_log, 1.0)
        self._estop_request: EstopReason | None = None
        self._estop_reset_request = False
        self._lock = threading.Lock()
        self.p: dict[str, Any] = {}
        if params is not None:
            self.configure(params, damper=damper)

    # ---- lifecycle ---------------------------------------------------------------------------

    def configure(self, params: Mapping[str, Any], *, damper: DamperLike | None = None) -> None:
        """Validate parameters, build the models, reset the state and open the CAN bus.

        Raises
        ------
        ParameterError
            Invalid parameter.
        BenchInitializationError
            DBC or bus cannot be opened, damper model unavailable.
        """
        p = resolve(EMULATOR_SCHEMA, params, 'bench_emulator')
        require(abs(p['actuator.initial_stroke_m']) < p['actuator.end_stop_m'],
                'bench_emulator.actuator.initial_stroke_m', p['actuator.initial_stroke_m'],
                'must lie inside the end stops')
        require(p['watchdog.command_timeout_s'] >= 2 * p['step_period_s'],
                'bench_emulator.watchdog.command_timeout_s', p['watchdog.command_timeout_s'],
                'must be >= 2 step periods')
        codec = BenchCodec.load(p['dbc_path'] or None)
        if damper is None:
            model = p['damper.model']
            dparams = unflatten({k[len('damper.params.'):]: v for k, v in p.items()
                                 if k.startswith('damper.params.')})
            if not dparams:
                dparams = dict(DEFAULT_DAMPER_PARAMS.get(model, {}))
            overrides = {k[len('damper.overrides.'):]: v for k, v in p.items()
                         if k.startswith('damper.overrides.')}
            damper = resolve_damper(p['damper.backend'], model, dparams,
                                    params_file=p['damper.params_file'], case=p['damper.case'],
                                    overrides=overrides)
        else:
            check_damper(damper)
        self.close()
        self.p = p
        self.codec = codec
        self.damper = damper
        self._reset_state()
        self._endpoint = CanEndpoint(BusConfig(
            p['can.interface'], p['can.channel'], p['can.bitrate'],
            p['can.receive_own_messages'], p['can.tx_timeout_s']))

    def _reset_state(self) -> None:
        p = self.p
        self.dt = p['step_period_s']
        self.t = 0.0
        self._t_base = 0.0
        self._steps = 0
        self.state = BenchState.INIT
        self.actuator = SecondOrderActuator(p['actuator.bandwidth_hz'], p['actuator.damping_ratio'],
                                            p['actuator.initial_stroke_m'])
        self._x_ref = self.actuator.x
        self._stop_x = self.actuator.x
        self._stop_v = 0.0
        self._stop_decel = p['actuator.safe_stop_decel_m_s2']
        self._delay_line: deque[tuple[float, float]] = deque()
        self._cmd_stroke = self.actuator.x
        self.faults: set[str] = set()
        self.temperature_c = p['thermal.initial_c']
        self.force_n = 0.0
        self.measured_force_n = 0.0
        self._force_limit_cmd = p['limits.force_trip_n']
        self._last_cmd_t: float | None = None
        self._cmd_echo = 0
        self._consecutive_invalid = 0
        self._idle_acks = 0
        self.cmd_rejects = 0
        self.cmd_lost = 0
        self.commands_received = 0
        self.host_state: int | None = None
        self.host_protocol_version: int | None = None
        self._next_fb2 = 0.0
        self._next_hb = 0.0
        self._estop_burst = 0
        self._estop_reason = EstopReason.OPERATOR
        self._rng_sensor = random.Random(p['sensor.seed'])
        self._rng_inject = random.Random(p['inject.seed'])
        self._inject_gap: dict[str, int] = {}
        self.injected = {'rx_dropped': 0, 'tx_dropped': 0, 'tx_bad_crc': 0,
                         'tx_counter_jump': 0}
        self._active_since: float | None = None
        self._frozen_fb: tuple[float, float] | None = None
        self._stuck_force: float | None = None
        self._tx = TxCounters(('BENCH_FB1', 'BENCH_FB2', 'BENCH_HEARTBEAT', 'BENCH_ESTOP'))
        self._cmd_id = self.codec.frame_id('HOST_CMD')
        self._stroke_range = self.codec.signal_range('BENCH_FB1', 'MeasStroke')
        self._velocity_range = self.codec.signal_range('BENCH_FB1', 'MeasVelocity')
        self.monitor = RxMonitor(self.codec, ('HOST_CMD', 'HOST_HEARTBEAT', 'HOST_ESTOP'),
                                 self.p['watchdog.max_counter_delta'])

    _what = 'bench emulator'

    # ---- local operator inputs (thread-safe) -----------------------------------------------------

    def trigger_estop(self, reason: EstopReason = EstopReason.OPERATOR) -> None:
        """Press the bench e-stop (takes effect at the next step)."""
        with self._lock:
            self._estop_request = reason

    def reset_estop(self) -> None:
        """Local e-stop reset: ESTOP -> SAFE_STOP at the next step (host must then send IDLE)."""
        with self._lock:
            self._estop_reset_request = True

    # ---- the step ------------------------------------------------------------------------------

    def step(self, dt: float | None = None) -> None:
        """Advance the emulator by one step: receive, supervise, move, measure, transmit.

        Parameters
        ----------
        dt : float, optional
            Step [s]; default ``step_period_s``.
        """
        dt = self.dt if dt is None else float(dt)
        if not dt > 0.0 or not math.isfinite(dt):
            raise ValueError(f'dt = {dt!r}: must be finite and > 0')
        endpoint = self.endpoint
        t = self.t
        p = self.p
        with self._lock:
            estop, self._estop_request = self._estop_request, None
            reset, self._estop_reset_request = self._estop_reset_request, False
        if self.state == BenchState.INIT:
            self.state = BenchState.IDLE
        if estop is not None:
            self._enter_estop(estop)
        if reset and self.state == BenchState.ESTOP:
            self.faults.discard('FltEstop')
            self.state = BenchState.SAFE_STOP
            self._idle_acks = 0
            _log.warning('bench e-stop reset locally: SAFE_STOP until the host sends IDLE')

        self._receive(endpoint, t)

        # command watchdog
        if (self._last_cmd_t is not None
                and t - self._last_cmd_t > p['watchdog.command_timeout_s'] + TIME_EPS_S
                and self.state in (BenchState.IDLE, BenchState.ACTIVE)):
            self._safe_stop('FltCmdTimeout', f'no valid HOST_CMD for {t - self._last_cmd_t:.4f} s')

        # supervision on the last measurement
        if self.state == BenchState.ACTIVE:
            limit = min(p['limits.force_trip_n'], self._force_limit_cmd)
            if abs(self.measured_force_n) > limit:
                self._safe_stop('FltForceLimit', f'|F| = {abs(self.measured_force_n):.0f} N > '
                                f'{limit:.0f} N')
            elif abs(self._x_ref - self.actuator.x) > p['actuator.max_following_error_m']:
                self._safe_stop('FltFollowingError', f'following error '
                                f'{abs(self._x_ref - self.actuator.x) * 1e3:.2f} mm')
        if self.temperature_c > p['thermal.max_c']:
            if 'FltOverTemperature' not in self.faults and self.state != BenchState.ESTOP:
                self._safe_stop('FltOverTemperature', f'oil {self.temperature_c:.1f} degC')
        elif self.temperature_c < p['thermal.max_c'] - TEMPERATURE_HYSTERESIS_K:
            self.faults.discard('FltOverTemperature')

        # reference
        act = self.actuator
        end = p['actuator.end_stop_m']
        if self.state == BenchState.ACTIVE:
            if self._active_since is None:
                self._active_since = t
            while self._delay_line and self._delay_line[0][0] <= t + TIME_EPS_S:
                self._cmd_stroke = self._delay_line.popleft()[1]
            dmax = p['actuator.max_velocity_m_s'] * dt
            if not self._injecting('inject.valve_stuck_after_s', t):
                self._x_ref += min(max(self._cmd_stroke - self._x_ref, -dmax), dmax)
        else:
            v = self._stop_v
            dv = min(abs(v), self._stop_decel * dt)
            self._stop_v = v - math.copysign(dv, v) if v else 0.0
            self._stop_x = min(max(self._stop_x + self._stop_v * dt, -0.98 * end), 0.98 * end)
            self._x_ref = self._stop_x

        # actuator and end stops
        act.step(self._x_ref, dt)
        if abs(act.x) >= end:
            act.x = math.copysign(end, act.x)
            act.v = 0.0
            if self.state not in (BenchState.ESTOP,):
                self._safe_stop('FltEndStop', f'end stop at {act.x * 1e3:+.1f} mm')

        # damper, thermal, sensors
        force = damper_force(self.damper, self.t, act.x, act.v, self.temperature_c)
        if not math.isfinite(force):
            force = 0.0
            self._safe_stop('FltForceSensor', 'damper model returned a non-finite force')
        self.force_n = force
        power = max(force * act.v, 0.0)
        self.temperature_c += dt * (power - (self.temperature_c - p['thermal.ambient_c'])
                                    / p['thermal.resistance_k_w']) / p['thermal.heat_capacity_j_k']
        measured = force + self._rng_sensor.gauss(0.0, p['sensor.force_noise_std_n']) \
            if p['sensor.force_noise_std_n'] > 0 else force
        res = p['sensor.force_resolution_n']
        if res > 0:
            measured = round(measured / res) * res
        frange = p['sensor.force_range_n']
        if abs(measured) > frange:
            measured = math.copysign(frange, measured)
            if 'FltForceSensor' not in self.faults:
                self._safe_stop('FltForceSensor', f'load cell saturated ({force:.0f} N)')
        if self._injecting('inject.force_stuck_after_s', t):
            if self._stuck_force is None:
                self._stuck_force = self.measured_force_n
                _log.warning('injected fault at %.3f s: load cell stuck at %.1f N', t,
                             self._stuck_force)
            measured = self._stuck_force
        self.measured_force_n = measured

        if dt == self.dt:
            self._steps += 1
            self.t = self._t_base + self._steps * dt
        else:
            self._t_base, self._steps = t + dt, 0
            self.t = self._t_base
        self._transmit(endpoint)

    def _receive(self, endpoint: CanEndpoint, t: float) -> None:
        p = self.p
        cmd_id = self._cmd_id
        p_drop = p['inject.rx_drop_probability']
        for msg in endpoint.rx.drain():
            if p_drop > 0.0 and msg.arbitration_id == cmd_id and not msg.is_error_frame:
                gap = self._inject_gap['rx'] = self._inject_gap.get('rx', 0) + 1
                if gap > p['inject.spacing'] and self._rng_inject.random() < p_drop:
                    self._inject_gap['rx'] = 0
                    self.injected['rx_dropped'] += 1
                    continue
            frame = self.monitor.accept(msg)
            if self.monitor.take_estop_request():
                self._enter_estop(EstopReason.WATCHDOG_OR_HOST)
            if frame is None:
                if msg.arbitration_id == cmd_id and not msg.is_error_frame:
                    self.cmd_rejects += 1
                    self._consecutive_invalid += 1
                    self._throttle.log(logging.WARNING, 'reject',
                                       f'HOST_CMD rejected: {self.monitor.last_fault}')
                    if (self._consecutive_invalid >= p['watchdog.max_invalid_commands']
                            and self.state in (BenchState.IDLE, BenchState.ACTIVE)):
                        self._safe_stop('FltCmdInvalid', f'{self._consecutive_invalid} '
                                        f'consecutive invalid HOST_CMD frames')
                continue
            if frame.name == 'HOST_CMD':
                self._on_command(frame, t)
            elif frame.name == 'HOST_HEARTBEAT':
                self.host_state = int(frame.signals['HostState'])
                self.host_protocol_version = int(frame.signals['HostProtocolVersion'])

    def _on_command(self, frame: DecodedFrame, t: float) -> None:
        sig = frame.signals
        self._last_cmd_t = t
        self._consecutive_invalid = 0
        self._cmd_echo = frame.counter
        self.cmd_lost += frame.lost
        self.commands_received += 1
        mode = int(sig['CmdMode'])
        stroke = float(sig['CmdStroke'])
        state = self.state
        if state == BenchState.ESTOP:
            return
        if state == BenchState.SAFE_STOP:
            if mode == CmdMode.IDLE:
                self._idle_acks += 1
                if self._idle_acks >= self.p['watchdog.reset_cycles'] and not (
                        self.faults & _SELF_CLEARING):
                    cleared = sorted(self.faults)
                    self.faults.clear()
                    self.state = BenchState.IDLE
                    _log.info('bench SAFE_STOP acknowledged by the host; IDLE (cleared %s)',
                              cleared)
            else:
                self._idle_acks = 0
            return
        if mode == CmdMode.SAFE_STOP:
            self._safe_stop('FltHostRequest', 'host commanded SAFE_STOP')
            return
        if state == BenchState.IDLE:
            if mode == CmdMode.ACTIVE:
                gap = abs(stroke - self.actuator.x)
                if self.faults or gap > self.p['actuator.activation_window_m']:
                    self._safe_stop('FltActivation', f'ACTIVE refused: command {gap * 1e3:.2f} mm '
                                    f'from the measured stroke, faults {sorted(self.faults)}')
                    return
                self.state = BenchState.ACTIVE
                self._delay_line.clear()
                self._cmd_stroke = self.actuator.x
                self._x_ref = self.actuator.x
                self._force_limit_cmd = float(sig['CmdForceLimit'])
                self._delay_line.append((t + self.p['actuator.transport_delay_s'], stroke))
                _log.info('bench ACTIVE at %.3f s, stroke %+.4f m', t, self.actuator.x)
            return
        # ACTIVE
        if mode == CmdMode.IDLE:
            self._begin_stop(self.p['actuator.safe_stop_decel_m_s2'])
            self.state = BenchState.IDLE
            _log.info('bench IDLE (controlled stop) at %.3f s', t)
            return
        self._force_limit_cmd = float(sig['CmdForceLimit'])
        self._delay_line.append((t + self.p['actuator.transport_delay_s'], stroke))

    def _injecting(self, key: str, t: float) -> bool:
        """Is the time-triggered injected fault ``key`` (``inject.*_after_s``) active at ``t``?"""
        after = self.p[key]
        return after >= 0.0 and self._active_since is not None and (
            t - self._active_since >= after - TIME_EPS_S)

    def _begin_stop(self, decel: float) -> None:
        if self.state == BenchState.ACTIVE:
            self._stop_x = self.actuator.x
            self._stop_v = self.actuator.v
        self._stop_decel = decel

    def _safe_stop(self, fault: str, why: str) -> None:
        new = fault not in self.faults
        self.faults.add(fault)
        if self.state in (BenchState.ESTOP, BenchState.SAFE_STOP):
            return
        self._begin_stop(self.p['actuator.safe_stop_decel_m_s2'])
        self.state = BenchState.SAFE_STOP
        self._idle_acks = 0
        if new:
            _log.warning('bench SAFE_STOP at %.3f s: %s (%s)', self.t, fault, why)

    def _enter_estop(self, reason: EstopReason) -> None:
        self.faults.add('FltEstop')
        if self.state == BenchState.ESTOP:
            return
        self._begin_stop(self.p['actuator.estop_decel_m_s2'])
        self._stop_decel = self.p['actuator.estop_decel_m_s2']
        self.state = BenchState.ESTOP
        self._estop_burst = ESTOP_BURST
        self._estop_reason = reason
        _log.warning('bench E-STOP at %.3f s (reason %s)', self.t, reason.name)

    # ---- transmit ---------------------------------------------------------------------------

    def _send_cyclic(self, endpoint: CanEndpoint, name: str, signals: dict[str, Any]) -> None:
        p = self.p
        jump = False
        corrupt = False
        gaps = self._inject_gap
        gaps[name] = gap = gaps.get(name, 0) + 1
        p_drop = p['inject.tx_drop_probability']
        p_crc = p['inject.tx_crc_error_probability']
        p_jump = p['inject.tx_counter_jump_probability']
        if p_drop + p_crc + p_jump > 0.0 and gap > p['inject.spacing']:
            r = self._rng_inject.random()
            if r < p_drop:
                gaps[name] = 0
                self._tx.next(name)
                self.injected['tx_dropped'] += 1
                return
            if r < p_drop + p_crc:
                gaps[name] = 0
                corrupt = True
            elif r < p_drop + p_crc + p_jump:
                gaps[name] = 0
                jump = True
        if jump:
            for _ in range(COUNTER_JUMP):
                self._tx.next(name)
            self.injected['tx_counter_jump'] += 1
        data = self.codec.encode(name, signals, self._tx.next(name))
        if corrupt:
            data = data[:7] + bytes((data[7] ^ 0x5A,))
            self.injected['tx_bad_crc'] += 1
        endpoint.send(self.codec.frame_id(name), data)

    def _transmit(self, endpoint: CanEndpoint) -> None:
        p = self.p
        act = self.actuator
        stroke = act.x + (self._rng_sensor.gauss(0.0, p['sensor.stroke_noise_std_m'])
                          if p['sensor.stroke_noise_std_m'] > 0 else 0.0)
        res = p['sensor.stroke_resolution_m']
        if res > 0:
            stroke = round(stroke / res) * res
        lo, hi = self._stroke_range
        stroke = min(max(stroke, lo), hi)
        lo, hi = self._velocity_range
        velocity = min(max(act.v, lo), hi)
        if self._injecting('inject.stroke_freeze_after_s', self.t):
            if self._frozen_fb is None:
                self._frozen_fb = (stroke, velocity)
                _log.warning('injected fault at %.3f s: stroke sensor frozen at %+.4f m', self.t,
                             stroke)
            stroke, velocity = self._frozen_fb
        self._send_cyclic(endpoint, 'BENCH_FB1', {
            'MeasForce': self.measured_force_n, 'MeasStroke': stroke, 'MeasVelocity': velocity,
            'BenchState': int(self.state), 'FaultActive': int(bool(self.faults))})
        t = self.t
        if t + TIME_EPS_S >= self._next_fb2:
            self._next_fb2 += p['timing.fb2_period_s']
            signals: dict[str, Any] = {name: int(name in self.faults) for name in FAULT_SIGNALS}
            signals.update({
                'OilTemperature': min(max(self.temperature_c, -40.0), 150.0),
                'CmdRejectCount': min(self.cmd_rejects, 255),
                'CmdLostCount': min(self.cmd_lost, 255),
                'CmdAliveEcho': self._cmd_echo})
            self._send_cyclic(endpoint, 'BENCH_FB2', signals)
        if t + TIME_EPS_S >= self._next_hb:
            self._next_hb += p['timing.heartbeat_period_s']
            data = self.codec.encode('BENCH_HEARTBEAT', {
                'BenchProtocolVersion': PROTOCOL_VERSION, 'BenchHbState': int(self.state),
                'BenchUptime': t % 4294967.0}, self._tx.next('BENCH_HEARTBEAT'))
            endpoint.send(self.codec.frame_id('BENCH_HEARTBEAT'), data)
        if self._estop_burst > 0:
            self._estop_burst -= 1
            data = self.codec.encode('BENCH_ESTOP', {'BenchEstopReason': int(self._estop_reason)},
                                     self._tx.next('BENCH_ESTOP'))
            endpoint.send(self.codec.frame_id('BENCH_ESTOP'), data)

    # ---- real time -------------------------------------------------------------------------

    def run(self, stop: threading.Event, duration_s: float | None = None) -> LoopStats:
        """Step in real time (absolute deadlines, ``step_period_s``) until ``stop`` is set.

        Returns
        -------
        LoopStats
            Cycles and overruns.
        """
        return run_periodic(lambda _now: self.step(), self.dt, stop, duration_s, logger=_log)

    # ---- introspection ----------------------------------------------------------------------

    @property
    def stroke_m(self) -> float:
        """True actuator/damper stroke [m]."""
        return self.actuator.x

    @property
    def velocity_m_s(self) -> float:
        """True stroke velocity [m/s]."""
        return self.actuator.v

    def status(self) -> dict[str, Any]:
        """A snapshot for monitoring (plain types)."""
        return {
            't_s': self.t, 'state': self.state.name, 'faults': sorted(self.faults),
            'stroke_m': self.actuator.x, 'velocity_m_s': self.actuator.v,
            'force_n': self.force_n, 'measured_force_n': self.measured_force_n,
            'temperature_c': self.temperature_c, 'commands_received': self.commands_received,
            'cmd_rejects': self.cmd_rejects, 'cmd_lost': self.cmd_lost,
            'rx': dict(self.monitor.counts), 'injected': dict(
                self.injected, stroke_frozen=self._frozen_fb is not None,
                force_stuck=self._stuck_force is not None,
                valve_stuck=self._injecting('inject.valve_stuck_after_s', self.t)),
            'tx_frames': self._endpoint.tx_frames if self._endpoint else 0,
            'host_state': self.host_state, 'host_protocol_version': self.host_protocol_version,
        }


def main(argv: Sequence[str] | None = None) -> int:
    """Console program: run the bench emulator in real time on a CAN bus.

    ``python -m panto_ros.bench.emulator --params config/bench.yaml --interface socketcan
    --channel vcan0``.  Ctrl-C (SIGINT) or SIGTERM stops it; SIGUSR1 presses the e-stop,
    SIGUSR2 resets it.
    """
    from panto_ros.bench.params import load_params_file

    parser = argparse.ArgumentParser(prog='bench_emulator', description=main.__doc__)
    parser.add_argument('--params', help='ROS 2 parameter file (section bench_emulator)')
    parser.add_argument('--interface', help='override can.interface')
    parser.add_argument('--channel', help='override can.channel')
    parser.add_argument('--duration', type=float, help='stop after this many seconds')
    parser.add_argument('--log-level', default='INFO')
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(),
                        format='%(asctime)s %(levelname)s %(name)s: %(message)s')
    params: dict[str, Any] = load_params_file(args.params, 'bench_emulator') if args.params else {}
    can_params = dict(params.get('can', {}))
    if args.interface:
        can_params['interface'] = args.interface
    if args.channel:
        can_params['channel'] = args.channel
    if can_params:
        params['can'] = can_params
    stop = threading.Event()
    with BenchEmulator(params) as emu:
        signal.signal(signal.SIGINT, lambda *_: stop.set())
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
        if hasattr(signal, 'SIGUSR1'):
            signal.signal(signal.SIGUSR1, lambda *_: emu.trigger_estop())
            signal.signal(signal.SIGUSR2, lambda *_: emu.reset_estop())
        _log.info('bench emulator on %s/%s, step %.4f s', emu.p['can.interface'],
                  emu.p['can.channel'], emu.dt)
        stats = emu.run(stop, args.duration)
        _log.info('stopped after %d cycles, %d overruns (max %.2f ms late)', stats.cycles,
                  stats.overruns, stats.max_lateness_s * 1e3)
    return 0


if __name__ == '__main__':  # pragma: no cover
    raise SystemExit(main())
