"""Host side of the damper bench: the bridge logic between the simulation and the CAN bench.

Independent of ROS: a node (or the embedded runner, or a test) drives it.

Procedure
---------
1. ``bridge = BenchBridge(); bridge.configure(params)`` validates every parameter, loads the DBC
   once, opens the bus with ``can.Bus(..., ignore_config=True)`` and starts a ``can.Notifier``.
   State INACTIVE: every :meth:`~BenchBridge.update` sends HOST_CMD with mode IDLE.
2. Every control cycle (1 kHz): ``cmd = bridge.update(t, s_target, sdot_target)``, then read
   ``bridge.force`` (:class:`ForceSample`, tension positive [N]) and feed it to the simulation.
3. ``bridge.activate(t)`` once the bench reports IDLE without faults: a soft start blends from
   the bench's *measured* stroke into the target trajectory over ``soft_start.duration_s``.
4. A fault (stale feedback, bad input, force limit, bench fault, bus-off, ...) latches and the
   bridge commands SAFE_STOP until ``bridge.reset_fault(t)``; ``bridge.trigger_estop()`` (any
   thread) sends HOST_ESTOP immediately and latches ESTOP.
5. ``bridge.status()`` (10-100 Hz) returns a plain dict for a diagnostics topic;
   ``bridge.close()`` (or the context manager) stops the notifier and shuts the bus down.

Command path, in this order, every cycle in RAMP/ACTIVE::

    target (s, sdot) --finite & plausible?--> [forward prediction, optional]
        --> soft-start blend --> stroke clamp --> velocity clamp
        --> slew limit |ds| <= v_max dt --> accel limit |dv| <= a_max dt --> strict DBC encode

Anything non-finite or implausible latches INPUT_INVALID; the frame of that cycle is already a
SAFE_STOP built from the last valid command, never from the bad input.

Delay measurement: see :mod:`panto_ros.bench.delay` (cross-correlation of commanded vs
measured stroke; the counter echo of BENCH_FB2 gives the pure link latency as a diagnostic).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
import enum
import itertools
import logging
import math
import threading
from typing import Any, Mapping

from panto_ros.bench.canio import BusConfig, CanEndpoint, EndpointOwner, Throttle
from panto_ros.bench.codec import (
    COUNTER_MODULO, FAULT_SIGNALS, PROTOCOL_VERSION, BenchCodec, BenchState, CmdMode,
    DecodedFrame, EstopReason, FrameError, HostState, RxMonitor, TxCounters,
)
from panto_ros.bench.delay import DelayEstimator, ForwardPredictor
from panto_ros.bench.params import CAN_SCHEMA, Spec, require, resolve
from panto_ros.errors import BenchOperationError, BenchTimeoutError

_log = logging.getLogger(__name__)

#: Parameters of the ``damper_bridge_node`` (dotted names, SI units).
BRIDGE_SCHEMA: dict[str, Spec | object] = {
    **CAN_SCHEMA,
    'cycle_period_s': Spec(0.001, lo=1e-4, hi=0.01, doc='nominal control period, s'),
    'limits.stroke_m': Spec(0.065, lo=0.0, hi=0.08, lo_open=True, doc='|stroke| clamp, m'),
    'limits.velocity_m_s': Spec(1.5, lo=0.0, hi=1.6, lo_open=True, doc='|velocity| clamp, m/s'),
    'limits.acceleration_m_s2': Spec(200.0, lo=0.0, hi=1e5, lo_open=True,
                                     doc='rate limit on the velocity command, m/s^2'),
    'limits.force_n': Spec(18000.0, lo=100.0, hi=20000.0,
                           doc='|measured force| that latches FORCE_LIMIT, N (CmdForceLimit '
                               'has 100 N steps)'),
    'limits.input_stroke_reject_m': Spec(0.1, lo=0.0, hi=10.0, lo_open=True,
                                         doc='|target stroke| beyond which input is invalid, m'),
    'limits.input_velocity_reject_m_s': Spec(5.0, lo=0.0, hi=100.0, lo_open=True,
                                             doc='|target velocity| deemed invalid, m/s'),
    'watchdog.feedback_timeout_s': Spec(0.01, lo=0.0, hi=1.0, lo_open=True, doc='s'),
    'watchdog.heartbeat_timeout_s': Spec(0.5, lo=0.0, hi=10.0, lo_open=True, doc='s'),
    'watchdog.cycle_overrun_s': Spec(0.01, lo=0.0, hi=1.0, lo_open=True,
                                     doc='gap between two updates that latches a fault, s'),
    'watchdog.bench_activation_timeout_s': Spec(0.05, lo=0.0, hi=1.0, lo_open=True, doc='s'),
    'watchdog.max_counter_delta': Spec(3, lo=1, hi=14),
    'watchdog.max_tx_errors': Spec(10, lo=1, hi=10000, doc='consecutive failed sends'),
    'soft_start.duration_s': Spec(2.0, lo=0.0, hi=60.0, lo_open=True, doc='s'),
    'timing.heartbeat_period_s': Spec(0.1, lo=1e-3, hi=10.0, doc='s'),
    'timing.bus_state_poll_s': Spec(0.1, lo=1e-3, hi=10.0, doc='s'),
    'estop.burst_frames': Spec(3, lo=1, hi=20),
    'delay.enabled': Spec(True),
    'delay.window_s': Spec(1.0, lo=0.05, hi=60.0, doc='s'),
    'delay.block_s': Spec(0.1, lo=0.001, hi=10.0, doc='s'),
    'delay.max_delay_s': Spec(0.03, lo=0.002, hi=0.5, doc='s'),
    'delay.min_excitation_m': Spec(2e-4, lo=0.0, hi=0.05, doc='m'),
    'delay.min_correlation': Spec(0.9, lo=0.0, hi=1.0),
    'delay.range_s': Spec(0.25, lo=0.0, hi=2.0,
                          doc='lag range of the decimated (coarse) estimator, s; 0 = off'),
    'delay.range_decimation': Spec(5, lo=2, hi=100, doc='coarse estimator step, cycles'),
    'delay.limit_s': Spec(0.05, lo=0.0, hi=2.0, lo_open=True,
                          doc='measured loop delay above this latches DELAY_LIMIT, s'),
    'delay.unmeasured_windows': Spec(5, lo=1, hi=10000,
                                     doc='consecutive excited windows without a valid estimate '
                                         'that latch DELAY_UNMEASURED'),
    'plausibility.enabled': Spec(True),
    'plausibility.following_tolerance_m': Spec(0.005, lo=0.0, hi=0.1, lo_open=True,
                                               doc='measured stroke outside the band of the '
                                                   'commands within the delay by more, m'),
    'plausibility.following_time_s': Spec(0.05, lo=0.0, hi=10.0, lo_open=True,
                                          doc='... for this long latches STROKE_NOT_FOLLOWING, s'),
    'plausibility.frozen_frames': Spec(50, lo=2, hi=100000,
                                       doc='BENCH_FB1 frames with a bit-identical stroke (force) '
                                           'while the command moved: STROKE_FROZEN '
                                           '(FORCE_FROZEN)'),
    'plausibility.frozen_min_motion_m': Spec(5e-4, lo=0.0, hi=0.1, lo_open=True,
                                             doc='commanded motion over those frames that makes '
                                                 'a frozen reading implausible, m'),
    'pairing.enabled': Spec(True, doc='node: command only from one kinematics writer'),
    'pairing.writer_id': Spec('', doc="node: the writer's identity; '' = first matched writer"),
    'trace.path': Spec('', doc="candump-style trace of every frame (.log/.asc/.blf/.csv/.trc by "
                               "extension, python-can can.Logger); '' = none"),
    'compensation.enabled': Spec(False),
    'compensation.source': Spec('measured', choices=('measured', 'fixed')),
    'compensation.fixed_delay_s': Spec(0.0, lo=0.0, hi=0.02, doc='s'),
    'compensation.max_delay_s': Spec(0.01, lo=0.0, hi=0.02, doc='s'),
    'compensation.order': Spec(1, lo=1, hi=2),
    'compensation.delay_rate_s_per_s': Spec(0.01, lo=0.0, hi=1.0, lo_open=True, doc='s/s'),
    'compensation.accel_filter_s': Spec(0.005, lo=0.0, hi=1.0, doc='s'),
}


class BridgeState(str, enum.Enum):
    """State of the bridge."""

    UNCONFIGURED = 'unconfigured'
    INACTIVE = 'inactive'
    RAMP = 'ramp'
    ACTIVE = 'active'
    SAFE_STOP = 'safe_stop'
    ESTOP = 'estop'


_HOST_STATE = {
    BridgeState.INACTIVE: HostState.INACTIVE, BridgeState.RAMP: HostState.RAMP,
    BridgeState.ACTIVE: HostState.ACTIVE, BridgeState.SAFE_STOP: HostState.SAFE_STOP,
    BridgeState.ESTOP: HostState.ESTOP,
}
_MOTION = (BridgeState.RAMP, BridgeState.ACTIVE)


class BridgeFault(str, enum.Enum):
    """Latched faults of the bridge."""

    FEEDBACK_TIMEOUT = 'feedback_timeout'
    HEARTBEAT_TIMEOUT = 'heartbeat_timeout'
    CYCLE_OVERRUN = 'cycle_overrun'
    INPUT_INVALID = 'input_invalid'
    TIME_INVALID = 'time_invalid'
    FORCE_LIMIT = 'force_limit'
    BENCH_FAULT = 'bench_fault'
    BENCH_NOT_ACTIVE = 'bench_not_active'
    BENCH_ESTOP = 'bench_estop'
    HOST_ESTOP = 'host_estop'
    BUS_OFF = 'bus_off'
    TX_FAILED = 'tx_failed'
    RX_FAILED = 'rx_failed'
    ENCODE_FAILED = 'encode_failed'
    PROTOCOL_MISMATCH = 'protocol_mismatch'
    DELAY_LIMIT = 'delay_limit'
    DELAY_UNMEASURED = 'delay_unmeasured'
    STROKE_NOT_FOLLOWING = 'stroke_not_following'
    STROKE_FROZEN = 'stroke_frozen'
    FORCE_FROZEN = 'force_frozen'
    ROGUE_WRITER = 'rogue_kinematics_writer'


_ESTOP_FAULTS = frozenset({BridgeFault.BENCH_ESTOP, BridgeFault.HOST_ESTOP})
#: Tolerance of time comparisons (float rounding of sums of periods) [s].
TIME_EPS_S = 1e-9


@dataclass(frozen=True)
class ForceSample:
    """The latest damper force measurement.

    Attributes
    ----------
    t_s : float
        Host time (the ``t`` of the :meth:`BenchBridge.update` that received it) [s].
    force_n : float
        Damper force, tension positive [N].
    stroke_m, velocity_m_s : float
        Measured stroke [m] and velocity [m/s], extension positive.
    bus_timestamp_s : float
        Driver receive timestamp (``can.Message.timestamp``, backend clock) [s].
    counter : int
        Alive counter of the BENCH_FB1 frame.
    valid : bool
        ``False`` once the feedback is older than ``watchdog.feedback_timeout_s``.
    """

    t_s: float
    force_n: float
    stroke_m: float
    velocity_m_s: float
    bus_timestamp_s: float
    counter: int
    valid: bool = True


@dataclass(frozen=True)
class BridgeCommand:
    """The HOST_CMD built (and sent) in one cycle.

    Attributes
    ----------
    t_s : float
        Host time of the cycle [s].
    mode : CmdMode
        Commanded mode.
    stroke_m, velocity_m_s : float
        Commanded stroke [m] and velocity [m/s] (after compensation and every clamp).
    counter : int
        Alive counter used.
    sent : bool
        The driver accepted the frame.
    state : BridgeState
        Bridge state after this cycle.
    """

    t_s: float
    mode: CmdMode
    stroke_m: float
    velocity_m_s: float
    counter: int
    sent: bool
    state: BridgeState


def _smoothstep(u: float) -> tuple[float, float]:
    """``w = 3u^2 - 2u^3`` and ``dw/du`` for ``u`` in [0, 1]."""
    return u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u)


class BenchBridge(EndpointOwner):
    """Host-side bench bridge: safety, watchdogs, soft start, delay measurement/compensation.

    All methods except :meth:`trigger_estop` must be called from one thread (the control loop).

    Parameters
    ----------
    params : mapping, optional
        If given, :meth:`configure` is called with it.
    """

    def __init__(self, params: Mapping[str, Any] | None = None) -> None:
        self._endpoint: CanEndpoint | None = None
        self._state = BridgeState.UNCONFIGURED
        self._estop_lock = threading.Lock()
        self._estop_pending: tuple[EstopReason, bool] | None = None
        self._throttle = Throttle(_log, 1.0)
        self.p: dict[str, Any] = {}
        if params is not None:
            self.configure(params)

    # ---- lifecycle ---------------------------------------------------------------------------

    def configure(self, params: Mapping[str, Any]) -> None:
        """Validate parameters, load the DBC, open the bus; state INACTIVE.

        Raises
        ------
        ParameterError
            Invalid parameter (names the dotted key).
        BenchInitializationError
            DBC or CAN bus cannot be opened.
        BenchOperationError
            Called while the bench is in motion (RAMP/ACTIVE).
        """
        if self._state in _MOTION:
            raise BenchOperationError(f'cannot reconfigure while {self._state.value}; '
                                      f'deactivate() first')
        p = resolve(BRIDGE_SCHEMA, params, 'damper_bridge_node')
        key = 'damper_bridge_node.'
        dt = p['cycle_period_s']
        require(p['watchdog.feedback_timeout_s'] >= 2 * dt, key + 'watchdog.feedback_timeout_s',
                p['watchdog.feedback_timeout_s'], 'must be >= 2 cycle periods')
        require(p['watchdog.cycle_overrun_s'] >= 2 * dt, key + 'watchdog.cycle_overrun_s',
                p['watchdog.cycle_overrun_s'], 'must be >= 2 cycle periods')
        require(p['limits.input_stroke_reject_m'] >= p['limits.stroke_m'],
                key + 'limits.input_stroke_reject_m', p['limits.input_stroke_reject_m'],
                'must be >= limits.stroke_m')
        require(p['limits.input_velocity_reject_m_s'] >= p['limits.velocity_m_s'],
                key + 'limits.input_velocity_reject_m_s', p['limits.input_velocity_reject_m_s'],
                'must be >= limits.velocity_m_s')
        require(p['delay.block_s'] <= p['delay.window_s'], key + 'delay.block_s',
                p['delay.block_s'], 'must be <= delay.window_s')
        require(p['delay.max_delay_s'] < 0.5 * p['delay.window_s'], key + 'delay.max_delay_s',
                p['delay.max_delay_s'], 'must be < delay.window_s / 2')
        require(p['delay.range_s'] == 0.0 or p['delay.max_delay_s'] < p['delay.range_s']
                < 0.5 * p['delay.window_s'], key + 'delay.range_s', p['delay.range_s'],
                'must be 0 (off) or between delay.max_delay_s and delay.window_s / 2')
        require(p['compensation.max_delay_s'] <= p['delay.max_delay_s'],
                key + 'compensation.max_delay_s', p['compensation.max_delay_s'],
                'must be <= delay.max_delay_s')
        require(not (p['compensation.enabled'] and p['compensation.source'] == 'measured'
                     and not p['delay.enabled']), key + 'compensation.source', 'measured',
                'needs delay.enabled')
        codec = BenchCodec.load(p['dbc_path'] or None)
        fb_cycle = codec.cycle_time_s('BENCH_FB1') or dt
        require(p['watchdog.feedback_timeout_s'] >= 2 * fb_cycle,
                key + 'watchdog.feedback_timeout_s', p['watchdog.feedback_timeout_s'],
                f'must be >= 2 BENCH_FB1 cycles ({fb_cycle} s)')
        hb_cycle = codec.cycle_time_s('BENCH_HEARTBEAT') or 0.0
        require(p['watchdog.heartbeat_timeout_s'] >= 2 * hb_cycle,
                key + 'watchdog.heartbeat_timeout_s', p['watchdog.heartbeat_timeout_s'],
                f'must be >= 2 BENCH_HEARTBEAT cycles ({hb_cycle} s)')
        self.close()
        self.p = p
        self.codec = codec
        self._dt = dt
        self._reset_state()
        try:
            self._endpoint = CanEndpoint(BusConfig(
                p['can.interface'], p['can.channel'], p['can.bitrate'],
                p['can.receive_own_messages'], p['can.tx_timeout_s']), trace=p['trace.path'])
        except BaseException:
            self.p = {}
            raise
        self._state = BridgeState.INACTIVE
        _log.info('bench bridge configured on %s/%s (%d bit/s), DBC %s', p['can.interface'],
                  p['can.channel'], p['can.bitrate'], codec.path)

    def _reset_state(self) -> None:
        p = self.p
        codec = self.codec
        self._monitor = RxMonitor(codec, ('BENCH_FB1', 'BENCH_FB2', 'BENCH_HEARTBEAT',
                                          'BENCH_ESTOP'), p['watchdog.max_counter_delta'])
        self._tx = TxCounters(('HOST_CMD', 'HOST_HEARTBEAT', 'HOST_ESTOP'))
        self._cmd_id = codec.frame_id('HOST_CMD')
        self._faults: dict[BridgeFault, str] = {}
        self._first_fault: BridgeFault | None = None
        self._t_prev: float | None = None
        self._t0: float | None = None
        self._next_hb = -math.inf
        self._next_poll = -math.inf
        self._estop_burst_left = 0
        self._estop_reason = EstopReason.OPERATOR
        # feedback
        self._fb_t: float | None = None
        self._force: ForceSample | None = None
        self._bench_state: BenchState | None = None
        self._bench_fault_active = False
        self._bench_faults: tuple[str, ...] = ()
        self._oil_c = math.nan
        self._bench_rejects = 0
        self._bench_lost = 0
        self._hb_t: float | None = None
        self._bench_version: int | None = None
        self._bus_state = 'unknown'
        # command path
        self._s_prev = 0.0
        self._v_prev = 0.0
        self._hold = 0.0
        self._t_act = 0.0
        self._s0 = 0.0
        self._last_cmd: BridgeCommand | None = None
        self._sent_t = [math.nan] * COUNTER_MODULO
        self._link_latency = math.nan
        self.clamp_counts = {'stroke': 0, 'velocity': 0, 'slew': 0, 'accel': 0}
        self.input_rejects = 0
        self.cycles = 0
        self.max_period_s = 0.0
        self._estimator = DelayEstimator(
            self._dt, p['delay.window_s'], p['delay.block_s'], p['delay.max_delay_s'],
            p['delay.min_excitation_m'], p['delay.min_correlation'])
        self._coarse = None if not p['delay.range_s'] else DelayEstimator(
            self._dt, p['delay.window_s'], p['delay.block_s'], p['delay.range_s'],
            p['delay.min_excitation_m'], p['delay.min_correlation'],
            decimation=p['delay.range_decimation'])
        self._delay_est = self._estimator.estimate
        self._delay_stage = 'fine'
        self._unmeasured = 0
        # host-side plausibility (issue 13 item 8)
        lag_max = max(p['delay.limit_s'], p['delay.range_s'], p['delay.max_delay_s'])
        self._cmd_hist: deque[float] = deque(maxlen=int(math.ceil(1.5 * lag_max / self._dt)) + 8)
        self._fb_raw: tuple[float, float] | None = None
        self._stroke_same = 0
        self._force_same = 0
        self._follow_bad_since: float | None = None
        self._follow_error = 0.0
        self._predictor = ForwardPredictor(
            self._dt, p['compensation.order'], p['compensation.max_delay_s'],
            p['compensation.delay_rate_s_per_s'], p['compensation.accel_filter_s'])

    _what = 'bench bridge'

    def close(self) -> None:
        """Stop the notifier and shut the bus down (idempotent); state UNCONFIGURED.

        No further frame is sent: the bench's command watchdog then stops it.
        """
        self._state = BridgeState.UNCONFIGURED
        super().close()

    # ---- operator actions ----------------------------------------------------------------------

    def activate(self, t: float) -> None:
        """Start moving: soft start from the bench's measured stroke into the target.

        Parameters
        ----------
        t : float
            Host time [s] (same clock as :meth:`update`).

        Raises
        ------
        BenchOperationError
            Not INACTIVE, bench not IDLE or reporting faults, protocol mismatch, bus-off, or
            measured stroke outside ``limits.stroke_m``.
        BenchTimeoutError
            No fresh BENCH_FB1 or no bench heartbeat.
        """
        endpoint = self.endpoint
        if self._state != BridgeState.INACTIVE:
            raise BenchOperationError(f'cannot activate in state {self._state.value}; '
                                      f'faults {self.faults}; reset_fault() first')
        self._consume_rx(endpoint, t)
        p = self.p
        if self._fb_t is None or t - self._fb_t > p['watchdog.feedback_timeout_s'] + TIME_EPS_S:
            raise BenchTimeoutError('no fresh BENCH_FB1: cannot activate')
        if self._hb_t is None or t - self._hb_t > p['watchdog.heartbeat_timeout_s'] + TIME_EPS_S:
            raise BenchTimeoutError('no bench heartbeat: cannot activate')
        if self._bench_version != PROTOCOL_VERSION:
            raise BenchOperationError(f'bench speaks protocol {self._bench_version}, host '
                                      f'{PROTOCOL_VERSION}')
        if self._monitor.bus_off or self._bus_state == 'error':
            raise BenchOperationError('CAN bus-off: cannot activate')
        if self._bench_state != BenchState.IDLE or self._bench_fault_active:
            state = None if self._bench_state is None else self._bench_state.name
            raise BenchOperationError(f'bench is {state} with faults {list(self._bench_faults)}; '
                                      f'it must be IDLE without faults')
        assert self._force is not None
        s0 = self._force.stroke_m
        if abs(s0) > p['limits.stroke_m']:
            raise BenchOperationError(f'measured stroke {s0:+.4f} m outside the limit '
                                      f'+-{p["limits.stroke_m"]} m')
        self._s0 = self._s_prev = self._hold = s0
        self._v_prev = 0.0
        self._t_act = t
        self._estimator.reset()
        if self._coarse is not None:
            self._coarse.reset()
        self._delay_est, self._delay_stage = self._estimator.estimate, 'fine'
        self._unmeasured = 0
        self._cmd_hist.clear()
        self._stroke_same = self._force_same = 0
        self._follow_bad_since = None
        self._predictor.reset()
        self._state = BridgeState.RAMP
        _log.info('bench bridge activated at t=%.3f s: soft start from %+.4f m over %.2f s', t,
                  s0, p['soft_start.duration_s'])

    def deactivate(self) -> None:
        """Stop moving without a fault: command IDLE (the bench performs a controlled stop)."""
        if self._state in _MOTION:
            self._state = BridgeState.INACTIVE
            _log.info('bench bridge deactivated')

    def reset_fault(self, t: float) -> None:
        """Clear latched faults (SAFE_STOP/ESTOP -> INACTIVE) once their causes are gone.

        The bench clears its own SAFE_STOP after receiving IDLE commands; a bench e-stop needs a
        local reset at the bench.

        Raises
        ------
        BenchTimeoutError
            The feedback is still stale.
        BenchOperationError
            Bus-off, or not configured.
        """
        endpoint = self.endpoint
        if self._state not in (BridgeState.SAFE_STOP, BridgeState.ESTOP):
            return
        self._consume_rx(endpoint, t)
        if (self._fb_t is None
                or t - self._fb_t > self.p['watchdog.feedback_timeout_s'] + TIME_EPS_S):
            raise BenchTimeoutError('bench feedback still stale: cannot reset')
        if self._monitor.bus_off or self._bus_state == 'error':
            raise BenchOperationError('CAN bus-off: cannot reset')
        _log.info('bench bridge faults reset: %s', [f.value for f in self._faults])
        self._faults.clear()
        self._first_fault = None
        self._state = BridgeState.INACTIVE

    def trigger_estop(self, reason: EstopReason = EstopReason.OPERATOR) -> None:
        """E-stop input (thread-safe): send HOST_ESTOP now, latch ESTOP at the next update.

        The software e-stop complements the hard-wired e-stop chain; it never replaces it.
        """
        endpoint = self._endpoint
        sent = endpoint is not None and self._send_estop_frame(endpoint, reason)
        with self._estop_lock:
            self._estop_pending = (reason, sent)

    # ---- the cycle --------------------------------------------------------------------------

    def update(self, t: float, stroke_m: float, velocity_m_s: float) -> BridgeCommand:
        """One control cycle: receive, supervise, shape and send HOST_CMD.

        Parameters
        ----------
        t : float
            Host time [s], monotonic (the loop clock or the simulation clock).
        stroke_m : float
            Target damper stroke from mid-stroke [m], extension positive.
        velocity_m_s : float
            Target stroke velocity [m/s].

        Returns
        -------
        BridgeCommand
            What was commanded.  Never derived from a non-finite or implausible input.

        Raises
        ------
        BenchOperationError
            If not configured.
        """
        endpoint = self.endpoint
        p = self.p
        dt_nom = self._dt
        # -- time
        t_prev = self._t_prev
        if not math.isfinite(t) or (t_prev is not None and t < t_prev):
            self._latch(BridgeFault.TIME_INVALID, f't = {t!r} after {t_prev!r}')
            t = (t_prev + dt_nom) if t_prev is not None else 0.0
        dt = dt_nom if t_prev is None else t - t_prev
        self._t_prev = t
        if self._t0 is None:
            self._t0 = t
        self.cycles += 1
        if t_prev is not None:
            self.max_period_s = max(self.max_period_s, dt)
            if dt > p['watchdog.cycle_overrun_s'] + TIME_EPS_S and self._state in _MOTION:
                self._latch(BridgeFault.CYCLE_OVERRUN, f'{dt * 1e3:.1f} ms between two updates')

        # -- receive
        self._consume_rx(endpoint, t)
        with self._estop_lock:
            estop, self._estop_pending = self._estop_pending, None
        if estop is not None:
            reason, sent_now = estop
            self._estop_reason = reason
            self._estop_burst_left = max(self._estop_burst_left,
                                         p['estop.burst_frames'] - int(sent_now))
            self._latch(BridgeFault.HOST_ESTOP, f'e-stop input ({reason.name})')

        # -- supervision
        fb_age = math.inf if self._fb_t is None else t - self._fb_t
        fb_fresh = fb_age <= p['watchdog.feedback_timeout_s'] + TIME_EPS_S
        if not fb_fresh and self._force is not None and self._force.valid:
            self._force = replace(self._force, valid=False)
        if t >= self._next_poll:
            self._next_poll = t + p['timing.bus_state_poll_s']
            self._bus_state = endpoint.bus_state()
        if self._state in _MOTION:
            self._supervise(endpoint, t, fb_age)

        # -- input check
        finite = math.isfinite(stroke_m) and math.isfinite(velocity_m_s)
        input_ok = (finite and abs(stroke_m) <= p['limits.input_stroke_reject_m']
                    and abs(velocity_m_s) <= p['limits.input_velocity_reject_m_s'])
        if not input_ok:
            self.input_rejects += 1
            if self._state in _MOTION:
                self._latch(BridgeFault.INPUT_INVALID,
                            f'target stroke {stroke_m!r} m, velocity {velocity_m_s!r} m/s')
            else:
                self._throttle.log(logging.WARNING, 'input',
                                   f'invalid target ignored while {self._state.value}: '
                                   f'{stroke_m!r} m, {velocity_m_s!r} m/s')

        # -- shape the command
        if self._state in _MOTION:
            mode = CmdMode.ACTIVE
            stroke, velocity = self._shape(t, dt, stroke_m, velocity_m_s)
        else:
            mode = CmdMode.IDLE if self._state == BridgeState.INACTIVE else CmdMode.SAFE_STOP
            if self._state == BridgeState.INACTIVE and self._force is not None:
                self._hold = min(max(self._force.stroke_m, -p['limits.stroke_m']),
                                 p['limits.stroke_m'])
            stroke, velocity = self._hold, 0.0
            self._s_prev, self._v_prev = stroke, 0.0

        cmd = self._send_command(endpoint, t, mode, stroke, velocity)
        if mode == CmdMode.ACTIVE and cmd.mode == CmdMode.ACTIVE and cmd.sent:
            self._hold = cmd.stroke_m
            if p['delay.enabled'] and self._force is not None:
                self._push_delay(cmd.stroke_m, self._force.stroke_m)
            if p['plausibility.enabled']:
                self._plausibility(t, cmd.stroke_m, fb_fresh)

        # -- heartbeat and e-stop repeats
        if t >= self._next_hb:
            self._next_hb = t + p['timing.heartbeat_period_s']
            self._send_heartbeat(endpoint, t)
        if self._estop_burst_left > 0:
            self._estop_burst_left -= 1
            self._send_estop_frame(endpoint, self._estop_reason)
        return cmd

    def _supervise(self, endpoint: CanEndpoint, t: float, fb_age: float) -> None:
        p = self.p
        if fb_age > p['watchdog.feedback_timeout_s'] + TIME_EPS_S:
            self._latch(BridgeFault.FEEDBACK_TIMEOUT, f'no valid BENCH_FB1 for {fb_age:.4f} s')
        hb_age = math.inf if self._hb_t is None else t - self._hb_t
        if hb_age > p['watchdog.heartbeat_timeout_s'] + TIME_EPS_S:
            self._latch(BridgeFault.HEARTBEAT_TIMEOUT, f'no bench heartbeat for {hb_age:.3f} s')
        bench = self._bench_state
        if bench == BenchState.ESTOP:
            self._latch(BridgeFault.BENCH_ESTOP, 'bench reports ESTOP')
        elif bench == BenchState.SAFE_STOP or self._bench_fault_active:
            self._latch(BridgeFault.BENCH_FAULT,
                        f'bench {None if bench is None else bench.name}, faults '
                        f'{list(self._bench_faults)}')
        elif bench != BenchState.ACTIVE and t - self._t_act > p[
                'watchdog.bench_activation_timeout_s'] + TIME_EPS_S:
            self._latch(BridgeFault.BENCH_NOT_ACTIVE,
                        f'bench still {None if bench is None else bench.name}')
        if self._force is not None and abs(self._force.force_n) > p['limits.force_n']:
            self._latch(BridgeFault.FORCE_LIMIT, f'|F| = {abs(self._force.force_n):.0f} N > '
                        f'{p["limits.force_n"]:.0f} N')
        if self._monitor.bus_off or self._bus_state == 'error':
            self._latch(BridgeFault.BUS_OFF, 'CAN controller bus-off')
        if endpoint.tx_consecutive_errors >= p['watchdog.max_tx_errors']:
            self._latch(BridgeFault.TX_FAILED, f'{endpoint.tx_consecutive_errors} failed sends: '
                        f'{endpoint.last_tx_error}')
        if not endpoint.notifier_alive:
            self._latch(BridgeFault.RX_FAILED, f'CAN receive thread died: {endpoint.rx.last_error}')

    def _push_delay(self, command: float, measured: float) -> None:
        """Feed both delay estimators; combine; latch DELAY_LIMIT / DELAY_UNMEASURED."""
        p = self.p
        fine_new = self._estimator.push(command, measured)
        coarse = self._coarse
        coarse_new = coarse is not None and coarse.push(command, measured)
        if not (fine_new or coarse_new):
            return
        fine = self._estimator.estimate
        # the coarse stage wins when it sees a delay beyond the fine range (the fine one then
        # has its peak at its edge, or a spurious one inside)
        if coarse is not None and coarse.estimate.valid and (
                not fine.valid or coarse.estimate.delay_s
                > self._estimator.max_lag * self._dt - 2.0 * coarse.dt):
            est, stage = coarse.estimate, 'coarse'
        else:
            est, stage = fine, 'fine'
        if not est.valid and coarse is not None and coarse.estimate.windows:
            est = replace(est, reason=f'fine: {fine.reason}; coarse: {coarse.estimate.reason}')
        self._delay_est, self._delay_stage = est, stage
        if est.valid:
            self._unmeasured = 0
            if est.delay_s > p['delay.limit_s'] and self._state in _MOTION:
                self._latch(BridgeFault.DELAY_LIMIT, f'measured loop delay {est.delay_s * 1e3:.1f}'
                            f' ms > {p["delay.limit_s"] * 1e3:.1f} ms')
            return
        judge = coarse if coarse is not None else self._estimator
        if not (coarse_new if coarse is not None else fine_new):
            return
        if judge.estimate.std_command_m < judge.min_excitation:
            self._unmeasured = 0            # no excitation: nothing to measure, no fault
            return
        self._unmeasured += 1
        if self._unmeasured >= p['delay.unmeasured_windows'] and self._state in _MOTION:
            rng = judge.max_lag * judge.dt
            self._latch(BridgeFault.DELAY_UNMEASURED,
                        f'loop delay not measurable in {self._unmeasured} windows (range '
                        f'{rng * 1e3:.0f} ms): {est.reason}')

    def _plausibility(self, t: float, command: float, fb_fresh: bool) -> None:
        """Host-side checks of the bench's measurements (the bench's own may have failed).

        * following: the measured stroke lies within ``following_tolerance_m`` of the range of
          the strokes commanded over the last ``1.5 tau + 3`` cycles (``tau`` the measured delay,
          or ``delay.limit_s`` while it is not measured), for no longer than
          ``following_time_s`` outside;
        * alive: stroke and force not bit-identical in ``frozen_frames`` + ``lags`` consecutive
          BENCH_FB1 frames while the stroke commanded over that span, older than ``lags``
          cycles, moved by ``frozen_min_motion_m`` or more (so a reading still waiting for a
          command within the delay is not called frozen).
        """
        p = self.p
        hist = self._cmd_hist
        hist.appendleft(command)
        force = self._force
        if force is None or not fb_fresh or self._state not in _MOTION:
            return
        est = self._delay_est
        tau = est.delay_s if est.valid else p['delay.limit_s']
        lags = int(math.ceil(1.5 * min(tau, p['delay.limit_s']) / self._dt)) + 3
        if len(hist) > lags:
            window = list(itertools.islice(hist, 0, lags + 1))
            m = force.stroke_m
            err = max(min(window) - m, m - max(window), 0.0)
            self._follow_error = err
            if err > p['plausibility.following_tolerance_m']:
                if self._follow_bad_since is None:
                    self._follow_bad_since = t
                elif t - self._follow_bad_since >= p['plausibility.following_time_s'] - TIME_EPS_S:
                    self._latch(BridgeFault.STROKE_NOT_FOLLOWING,
                                f'measured stroke {m * 1e3:+.2f} mm is {err * 1e3:.2f} mm outside '
                                f'the commands of the last {lags} cycles for '
                                f'{(t - self._follow_bad_since) * 1e3:.0f} ms')
            else:
                self._follow_bad_since = None
        # a reading identical over the last count + 1 frames must have shown the commands of
        # that span older than the (upper bound of the) delay: frames + lags frames needed
        frames = p['plausibility.frozen_frames']
        for count, fault, what in ((self._stroke_same, BridgeFault.STROKE_FROZEN, 'stroke'),
                                   (self._force_same, BridgeFault.FORCE_FROZEN, 'force')):
            if count + 1 >= frames + lags and len(hist) > lags:
                span = list(itertools.islice(hist, lags, count + 1))
                motion = max(span) - min(span)
                if motion >= p['plausibility.frozen_min_motion_m']:
                    value = force.stroke_m * 1e3 if what == 'stroke' else force.force_n
                    unit = 'mm' if what == 'stroke' else 'N'
                    self._latch(fault, f'measured {what} bit-identical ({value:.3f} {unit}) in '
                                f'{count + 1} frames while the command moved {motion * 1e3:.2f} mm')

    def _shape(self, t: float, dt: float, stroke: float, velocity: float) -> tuple[float, float]:
        """Compensation, soft start and every clamp; called only with finite, plausible input."""
        p = self.p
        if p['compensation.enabled']:
            if p['compensation.source'] == 'fixed':
                tau = p['compensation.fixed_delay_s']
            else:
                est = self._delay_est
                tau = est.delay_s if est.valid else math.nan
            stroke, velocity = self._predictor.predict(stroke, velocity, tau, dt)
        if self._state == BridgeState.RAMP:
            duration = p['soft_start.duration_s']
            u = (t - self._t_act) / duration
            if u >= 1.0:
                self._state = BridgeState.ACTIVE
                _log.info('bench bridge soft start complete at t=%.3f s', t)
            else:
                u = max(u, 0.0)
                w, dw = _smoothstep(u)
                offset = stroke - self._s0
                stroke = self._s0 + w * offset
                velocity = w * velocity + dw / duration * offset
        lim_s = p['limits.stroke_m']
        lim_v = p['limits.velocity_m_s']
        counts = self.clamp_counts
        if abs(stroke) > lim_s:
            counts['stroke'] += 1
            stroke = math.copysign(lim_s, stroke)
            if velocity * stroke > 0.0:
                velocity = 0.0
        if abs(velocity) > lim_v:
            counts['velocity'] += 1
            velocity = math.copysign(lim_v, velocity)
        dt_eff = min(max(dt, 0.0), 2.0 * self._dt)
        ds_max = lim_v * dt_eff
        ds = stroke - self._s_prev
        if abs(ds) > ds_max:
            counts['slew'] += 1
            stroke = self._s_prev + math.copysign(ds_max, ds)
        dv_max = p['limits.acceleration_m_s2'] * dt_eff
        dv = velocity - self._v_prev
        if abs(dv) > dv_max:
            counts['accel'] += 1
            velocity = self._v_prev + math.copysign(dv_max, dv)
        stroke = min(max(stroke, -lim_s), lim_s)
        velocity = min(max(velocity, -lim_v), lim_v)
        self._s_prev, self._v_prev = stroke, velocity
        return stroke, velocity

    def _send_command(self, endpoint: CanEndpoint, t: float, mode: CmdMode, stroke: float,
                      velocity: float) -> BridgeCommand:
        signals = {'CmdStroke': stroke, 'CmdVelocity': velocity, 'CmdMode': int(mode),
                   'CmdForceLimit': self._force_limit_signal()}
        counter = self._tx.peek('HOST_CMD')
        try:
            data = self.codec.encode('HOST_CMD', signals, counter)
        except FrameError as err:
            self._latch(BridgeFault.ENCODE_FAILED, str(err))
            mode, stroke, velocity = CmdMode.SAFE_STOP, self._safe_hold(), 0.0
            signals.update(CmdStroke=stroke, CmdVelocity=velocity, CmdMode=int(mode))
            try:
                data = self.codec.encode('HOST_CMD', signals, counter)
            except FrameError:  # pragma: no cover - the hold value is always encodable
                return BridgeCommand(t, mode, stroke, velocity, counter, False, self._state)
        self._tx.commit('HOST_CMD', counter)
        sent = endpoint.send(self._cmd_id, data)
        if sent:
            self._sent_t[counter] = t
        elif endpoint.tx_errors:
            self._throttle.log(logging.WARNING, 'tx', f'HOST_CMD send failed: '
                               f'{endpoint.last_tx_error}')
        cmd = BridgeCommand(t, mode, stroke, velocity, counter, sent, self._state)
        self._last_cmd = cmd
        return cmd

    def _force_limit_signal(self) -> float:
        limit = self.p['limits.force_n']
        return math.floor(limit / 100.0) * 100.0

    def _safe_hold(self) -> float:
        lim = self.p['limits.stroke_m']
        hold = self._hold if math.isfinite(self._hold) else 0.0
        return min(max(hold, -lim), lim)

    def _send_heartbeat(self, endpoint: CanEndpoint, t: float) -> None:
        uptime = (t - (self._t0 if self._t0 is not None else t)) % 4294967.0
        state = _HOST_STATE.get(self._state, HostState.INACTIVE)
        try:
            data = self.codec.encode('HOST_HEARTBEAT', {
                'HostProtocolVersion': PROTOCOL_VERSION, 'HostState': int(state),
                'HostUptime': max(uptime, 0.0)}, self._tx.next('HOST_HEARTBEAT'))
        except FrameError as err:  # pragma: no cover - all values are in range by construction
            self._throttle.log(logging.ERROR, 'hb', f'heartbeat not encodable: {err}')
            return
        endpoint.send(self.codec.frame_id('HOST_HEARTBEAT'), data)

    def _send_estop_frame(self, endpoint: CanEndpoint, reason: EstopReason) -> bool:
        data = self.codec.encode('HOST_ESTOP', {'HostEstopReason': int(reason)},
                                 self._tx.next('HOST_ESTOP'))
        return endpoint.send(self.codec.frame_id('HOST_ESTOP'), data)

    # ---- receive ----------------------------------------------------------------------------

    def _consume_rx(self, endpoint: CanEndpoint, t: float) -> None:
        monitor = self._monitor
        bus_off_events = monitor.counts['bus_off']
        for msg in endpoint.rx.drain():
            frame = monitor.accept(msg)
            if monitor.take_estop_request():
                self._latch(BridgeFault.BENCH_ESTOP, 'BENCH_ESTOP frame received')
            if frame is None:
                if monitor.last_fault:
                    self._throttle.log(logging.WARNING, 'rx', f'bench frame rejected: '
                                       f'{monitor.last_fault}')
                continue
            name = frame.name
            if name == 'BENCH_FB1':
                self._on_fb1(frame, t)
            elif name == 'BENCH_FB2':
                self._on_fb2(frame, t)
            elif name == 'BENCH_HEARTBEAT':
                self._hb_t = t
                self._bench_version = int(frame.signals['BenchProtocolVersion'])
                if self._bench_version != PROTOCOL_VERSION:
                    self._latch(BridgeFault.PROTOCOL_MISMATCH,
                                f'bench protocol {self._bench_version} != {PROTOCOL_VERSION}')
        if monitor.counts['bus_off'] > bus_off_events and self._state in _MOTION:
            # edge-triggered: frames received after the error frame must not hide it
            self._latch(BridgeFault.BUS_OFF, 'bus-off error frame received')

    def _on_fb1(self, frame: DecodedFrame, t: float) -> None:
        sig = frame.signals
        self._fb_t = t
        raw = (float(sig['MeasStroke']), float(sig['MeasForce']))
        prev = self._fb_raw
        self._stroke_same = self._stroke_same + 1 if prev and raw[0] == prev[0] else 0
        self._force_same = self._force_same + 1 if prev and raw[1] == prev[1] else 0
        self._fb_raw = raw
        self._force = ForceSample(t, raw[1], raw[0],
                                  float(sig['MeasVelocity']), frame.timestamp, frame.counter)
        self._bench_state = BenchState(int(sig['BenchState']))
        self._bench_fault_active = bool(sig['FaultActive'])

    def _on_fb2(self, frame: DecodedFrame, t: float) -> None:
        sig = frame.signals
        self._oil_c = float(sig['OilTemperature'])
        self._bench_faults = tuple(name for name in FAULT_SIGNALS if sig[name])
        self._bench_rejects = int(sig['CmdRejectCount'])
        self._bench_lost = int(sig['CmdLostCount'])
        sent = self._sent_t[int(sig['CmdAliveEcho'])]
        latency = t - sent
        if math.isfinite(latency) and 0.0 <= latency < COUNTER_MODULO * self._dt:
            self._link_latency = latency

    # ---- faults -----------------------------------------------------------------------------

    def _latch(self, fault: BridgeFault, why: str) -> None:
        if fault in self._faults:
            return
        self._faults[fault] = why
        if self._first_fault is None:
            self._first_fault = fault
        if fault in _ESTOP_FAULTS or self._state == BridgeState.ESTOP:
            new_state = BridgeState.ESTOP
        else:
            new_state = BridgeState.SAFE_STOP
        if new_state != self._state:
            if self._state in _MOTION:
                self._hold = self._safe_hold()
            _log.warning('bench bridge %s -> %s: %s (%s)', self._state.value, new_state.value,
                         fault.value, why)
            self._state = new_state
        else:
            _log.warning('bench bridge fault %s while %s: %s', fault.value, self._state.value,
                         why)

    # ---- outputs ----------------------------------------------------------------------------

    @property
    def state(self) -> BridgeState:
        """Current bridge state."""
        return self._state

    @property
    def faults(self) -> list[str]:
        """Latched faults, in order of occurrence."""
        return [f.value for f in self._faults]

    @property
    def force(self) -> ForceSample | None:
        """Latest measured damper force (tension positive) with its timestamp, or ``None``."""
        return self._force

    @property
    def delay_s(self) -> float:
        """Measured command -> measured-stroke delay [s] (``nan`` until a valid window)."""
        return self._delay_est.delay_s

    @property
    def delay_estimate(self) -> Any:
        """The full :class:`~panto_ros.bench.delay.DelayEstimate` (fine or coarse stage)."""
        return self._delay_est

    def report_fault(self, fault: BridgeFault, why: str) -> None:
        """Latch a fault found outside the bridge (e.g. a second kinematics writer): SAFE_STOP.

        Call from the control-loop thread.
        """
        self._latch(BridgeFault(fault), why)

    @property
    def compensation_delay_s(self) -> float:
        """Delay currently compensated by forward prediction [s] (0 when disabled)."""
        return self._predictor.tau if self.p.get('compensation.enabled') else 0.0

    @property
    def last_command(self) -> BridgeCommand | None:
        """The command of the last cycle."""
        return self._last_cmd

    def status(self) -> dict[str, Any]:
        """Monitoring snapshot (plain types), e.g. for ``diagnostic_msgs/DiagnosticStatus``.

        Keys: ``state``, ``faults`` (latched, ordered), ``first_fault``, ``fault_detail``,
        ``bench_state``, ``bench_fault_active``, ``bench_faults``, ``bench_cmd_rejects``,
        ``bench_cmd_lost``, ``oil_temperature_c``, ``feedback_age_s``, ``heartbeat_age_s``,
        ``force_n``, ``stroke_m``, ``velocity_m_s``, ``force_valid``, ``can`` (receive counters
        of :data:`~panto_ros.bench.codec.RX_COUNTERS` plus ``tx_frames``, ``tx_errors``,
        ``rx_overflow``, ``rx_thread_errors``, ``bus_state``), ``clamps``, ``input_rejects``,
        ``delay_s``, ``delay_valid``, ``delay_correlation``, ``delay_reason``,
        ``link_latency_s``, ``compensation_enabled``, ``compensation_delay_s``, ``cycles``,
        ``max_period_s``.
        """
        if not self.p:
            return {'state': self._state.value, 'faults': []}
        endpoint = self._endpoint
        t = self._t_prev
        est = self._delay_est
        force = self._force
        can_counts: dict[str, Any] = dict(self._monitor.counts)
        if endpoint is not None:
            can_counts.update(tx_frames=endpoint.tx_frames, tx_errors=endpoint.tx_errors,
                              rx_overflow=endpoint.rx.overflow,
                              rx_thread_errors=endpoint.rx.errors)
        can_counts['bus_state'] = 'bus_off' if self._monitor.bus_off else self._bus_state
        return {
            'state': self._state.value,
            'faults': self.faults,
            'first_fault': None if self._first_fault is None else self._first_fault.value,
            'fault_detail': {f.value: why for f, why in self._faults.items()},
            'bench_state': None if self._bench_state is None else self._bench_state.name,
            'bench_fault_active': self._bench_fault_active,
            'bench_faults': list(self._bench_faults),
            'bench_cmd_rejects': self._bench_rejects,
            'bench_cmd_lost': self._bench_lost,
            'oil_temperature_c': self._oil_c,
            'feedback_age_s': math.inf if t is None or self._fb_t is None else t - self._fb_t,
            'heartbeat_age_s': math.inf if t is None or self._hb_t is None else t - self._hb_t,
            'force_n': math.nan if force is None else force.force_n,
            'stroke_m': math.nan if force is None else force.stroke_m,
            'velocity_m_s': math.nan if force is None else force.velocity_m_s,
            'force_valid': bool(force is not None and force.valid),
            'can': can_counts,
            'clamps': dict(self.clamp_counts),
            'input_rejects': self.input_rejects,
            'delay_s': est.delay_s,
            'delay_valid': est.valid,
            'delay_correlation': est.correlation,
            'delay_reason': est.reason,
            'delay_stage': self._delay_stage,
            'delay_limit_s': self.p['delay.limit_s'],
            'following_error_m': self._follow_error,
            'stroke_same_frames': self._stroke_same,
            'force_same_frames': self._force_same,
            'link_latency_s': self._link_latency,
            'compensation_enabled': bool(self.p['compensation.enabled']),
            'compensation_delay_s': self.compensation_delay_s,
            'cycles': self.cycles,
            'max_period_s': self.max_period_s,
            'cmd_mode': None if self._last_cmd is None else self._last_cmd.mode.name,
            'cmd_stroke_m': math.nan if self._last_cmd is None else self._last_cmd.stroke_m,
        }
