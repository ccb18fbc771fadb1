"""Bench faults injected on purpose: each is detected, latched with its name, reported, safe-stopped.

Issue 13 items 5, 6, 8 (and the emulator side of 7): loop delays the bridge must refuse, sensors
and a valve that fail while every frame stays well-formed, and a CAN trace of the run that
survives the fault.  The truth of each test is the injected fault itself (its time and kind are
set by the test, independently of the bridge's detection) and, for delays, the analytic loop
delay of the emulated bench (transport delay + half a step + the actuator's ``2 zeta / w``).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Iterator

import can
import pytest

from panto_ros.bench.bridge import BenchBridge, BridgeState
from panto_ros.bench.codec import CmdMode
from panto_ros.bench.testing import (
    LockstepRig, bus_leak_guard, can_test_settings, merge_params, rig_factory,
)
from panto_ros.bench.trace import decode_trace, read_trace, replay, summary

pytestmark = pytest.mark.can_bus

DT = 0.001
#: Fast-running settings: windows of 0.4 s in steps of 0.05 s, coarse range 0.15 s (production:
#: 1 s, 0.1 s, 0.25 s; the first coarse estimate comes after range + window).
BRIDGE: dict[str, Any] = {'soft_start': {'duration_s': 0.05},
                          'delay': {'window_s': 0.4, 'block_s': 0.05, 'range_s': 0.15}}
FIRST_ESTIMATE_S = 0.15 + 0.4
EMULATOR: dict[str, Any] = {'damper': {'backend': 'builtin', 'model': 'bilinear'},
                            'sensor': {'seed': 3}}
HOST_IDS = (0x010, 0x100, 0x700)   # HOST_ESTOP, HOST_CMD, HOST_HEARTBEAT (config/bench.dbc)


merge = merge_params


@pytest.fixture(autouse=True)
def _no_leaked_bus() -> Iterator[None]:
    with bus_leak_guard():
        yield


@pytest.fixture
def make_rig(request: pytest.FixtureRequest) -> Iterator[Callable[..., LockstepRig]]:
    with rig_factory(request.node.name[:20], BRIDGE, EMULATOR) as make:
        yield make


def motion(t: float) -> tuple[float, float]:
    """Target stroke [m] and velocity [m/s]: 1.3 Hz, 10 mm + 4.7 Hz, 3 mm (pantograph-like)."""
    w1, w2 = 2 * math.pi * 1.3, 2 * math.pi * 4.7
    return (0.010 * math.sin(w1 * t) + 0.003 * math.sin(w2 * t + 0.3),
            0.010 * w1 * math.cos(w1 * t) + 0.003 * w2 * math.cos(w2 * t + 0.3))


def start(rig: LockstepRig) -> float:
    """Frames while INACTIVE, then activate; return the host time of activation."""
    rig.run(30, lambda t: motion(t))
    t_act = rig.t
    rig.bridge.activate(t_act)
    return t_act


def expected_loop_delay(rig: LockstepRig, transport_s: float) -> float:
    act = rig.emulator.actuator
    return transport_s + DT / 2 + act.group_delay_s


def run_until_fault(rig: LockstepRig, max_s: float) -> float:
    """Tick with :func:`motion` until the bridge latches a fault; return the host time then."""
    rig.run_until(lambda: bool(rig.bridge.faults), int(max_s / DT), motion)
    return rig.t


def assert_safe_stopped(rig: LockstepRig, n: int = 20) -> None:
    """The bridge stays in SAFE_STOP and every HOST_CMD after the fault says SAFE_STOP."""
    sent_before = len(rig.commands)
    rig.run(n, motion)
    assert rig.bridge.state is BridgeState.SAFE_STOP
    assert all(c.mode == CmdMode.SAFE_STOP for c in rig.commands[sent_before:])
    codec = rig.bridge.codec
    cmds = [codec.decode(0x100, bytes(m.data)) for m in rig.all_frames()
            if m.arbitration_id == 0x100]
    assert cmds[-1].signals['CmdMode'] == CmdMode.SAFE_STOP


# ---- item 5: loop delay -----------------------------------------------------------------------

def test_80ms_loop_delay_is_measured_when_allowed(make_rig: Callable[..., LockstepRig]) -> None:
    """The coarse stage measures 80 ms (the old 30 ms range reported nan)."""
    rig = make_rig(bridge={'delay': {'limit_s': 0.2}},
                   emulator={'actuator': {'transport_delay_s': 0.08}})
    start(rig)
    rig.run(int((FIRST_ESTIMATE_S + 0.1) / DT), motion)
    st = rig.bridge.status()
    assert st['faults'] == [], st['fault_detail']
    assert st['delay_valid'] and st['delay_stage'] == 'coarse'
    assert st['delay_s'] == pytest.approx(expected_loop_delay(rig, 0.08), abs=1.5e-3)
    assert st['delay_correlation'] > 0.99


def test_delay_above_the_limit_latches_a_named_fault(make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig(emulator={'actuator': {'transport_delay_s': 0.08}})
    t_act = start(rig)
    t_fault = run_until_fault(rig, 1.0)
    st = rig.bridge.status()
    assert 'delay_limit' in st['faults'], st['fault_detail']
    # with the first coarse estimate: lag history (range) + one window after activation
    assert t_fault - t_act < FIRST_ESTIMATE_S + 0.05
    detail = st['fault_detail']['delay_limit']
    measured_ms = float(detail.split('measured loop delay ')[1].split(' ms')[0])
    assert measured_ms == pytest.approx(expected_loop_delay(rig, 0.08) * 1e3, abs=1.5)
    assert '50.0 ms' in detail
    assert_safe_stopped(rig)


def test_delay_beyond_the_range_is_a_fault(make_rig: Callable[..., LockstepRig]) -> None:
    """0.5 s: not measurable (range 0.15 s); with the plausibility off, DELAY_UNMEASURED."""
    rig = make_rig(bridge={'plausibility': {'enabled': False}},
                   emulator={'actuator': {'transport_delay_s': 0.5}})
    t_act = start(rig)
    t_fault = run_until_fault(rig, 1.5)
    st = rig.bridge.status()
    assert st['first_fault'] == 'delay_unmeasured', st['fault_detail']
    assert 'not measurable in 5 windows (range 150 ms)' in st['fault_detail']['delay_unmeasured']
    # the first window, then 4 more of 0.05 s
    assert FIRST_ESTIMATE_S + 0.15 < t_fault - t_act < FIRST_ESTIMATE_S + 0.25
    assert math.isnan(st['delay_s']) and not st['delay_valid']
    assert_safe_stopped(rig)


def test_half_second_delay_stops_within_a_fraction_of_a_second(
        make_rig: Callable[..., LockstepRig]) -> None:
    """Defaults: the following check catches a 0.5 s delay long before the delay windows."""
    rig = make_rig(emulator={'actuator': {'transport_delay_s': 0.5}})
    t_act = start(rig)
    t_fault = run_until_fault(rig, 1.0)
    # the stroke stands still while the commands of the last 0.5 s move: not following, or (the
    # same finding) a reading that does not change although it should have
    assert rig.bridge.status()['first_fault'] in ('stroke_not_following', 'stroke_frozen')
    assert t_fault - t_act < 0.5
    assert_safe_stopped(rig)


def test_unexcited_bench_is_not_a_delay_fault(make_rig: Callable[..., LockstepRig]) -> None:
    """A pantograph at rest gives no excitation: no estimate, and no fault for it."""
    rig = make_rig(emulator={'actuator': {'transport_delay_s': 0.5}})
    start(rig)
    rig.run(int((FIRST_ESTIMATE_S + 0.4) / DT), lambda t: (0.0, 0.0))
    st = rig.bridge.status()
    assert st['faults'] == [] and st['state'] == 'active'
    assert 'excitation' in st['delay_reason']


# ---- item 8: plausibility ---------------------------------------------------------------------

@pytest.mark.parametrize('fault, expected, extra', [
    ('stroke_freeze_after_s', 'stroke_frozen', {}),
    ('force_stuck_after_s', 'force_frozen', {}),
    # a real stroke sensor is never bit-identical: with noise only the following check can tell
    ('valve_stuck_after_s', 'stroke_not_following', {'stroke_noise_std_m': 2e-6}),
])
def test_sensor_and_valve_faults_with_good_frames_latch_a_named_fault(
        make_rig: Callable[..., LockstepRig], fault: str, expected: str,
        extra: dict[str, Any]) -> None:
    after = FIRST_ESTIMATE_S + 0.1                # once the delay is measured
    rig = make_rig(emulator={'inject': {fault: after}, 'sensor': dict(extra)})
    t_act = start(rig)
    t_fault = run_until_fault(rig, after + 0.6)
    st = rig.bridge.status()
    assert st['first_fault'] == expected, st['fault_detail']
    injected = rig.emulator.status()['injected']
    assert injected[{'stroke_freeze_after_s': 'stroke_frozen', 'force_stuck_after_s':
                     'force_stuck', 'valve_stuck_after_s': 'valve_stuck'}[fault]]
    # detection time after the injection (the emulator turns ACTIVE ~2 cycles after t_act)
    lag = t_fault - t_act - after
    if expected.endswith('frozen'):
        assert 0.05 < lag < 0.07, lag           # 50 frames + 1.5 x the ~6 ms delay + 3
    else:
        assert 0.05 < lag < 0.4, lag            # tolerance reached + 50 ms
    # every frame stayed well-formed: nothing rejected, the bench saw no fault of its own
    can_counts = st['can']
    assert can_counts['frames'] == can_counts['accepted'] > 0
    assert st['bench_faults'] == [] and not st['bench_fault_active']
    assert_safe_stopped(rig)


def test_frozen_sensors_at_rest_are_not_faults(make_rig: Callable[..., LockstepRig]) -> None:
    """Bit-identical readings are implausible only while the command moves."""
    rig = make_rig(emulator={'inject': {'stroke_freeze_after_s': 0.1, 'force_stuck_after_s': 0.1},
                             'sensor': {'force_noise_std_n': 0.0}})
    start(rig)
    rig.run(500, lambda t: (0.0, 0.0))
    st = rig.bridge.status()
    assert st['faults'] == [] and st['stroke_same_frames'] > 300, st


def test_healthy_bench_trips_no_plausibility_check(make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig(emulator={'actuator': {'transport_delay_s': 0.003}})
    start(rig)
    rig.run(int((FIRST_ESTIMATE_S + 0.6) / DT), motion)
    st = rig.bridge.status()
    assert st['faults'] == [], st['fault_detail']
    assert st['following_error_m'] < 0.001


# ---- item 6: trace ----------------------------------------------------------------------------

def _signature(frames: list[Any]) -> list[tuple[Any, ...]]:
    return [(f.name, f.counter, tuple(sorted(f.signals.items())), f.fault) for f in frames]


@pytest.mark.parametrize('ext', ['log', 'asc', 'blf'])
def test_trace_of_a_faulted_run_replays_to_the_same_decoded_frames(
        make_rig: Callable[..., LockstepRig], tmp_path: Path, ext: str) -> None:
    """Recorded by the bridge, read back with can.LogReader: the frames the sniffer saw."""
    path = tmp_path / f'run.{ext}'
    rig = make_rig(bridge={'trace': {'path': str(path)}},
                   emulator={'inject': {'tx_crc_error_probability': 0.01, 'seed': 4,
                                        'force_stuck_after_s': 0.2}})
    start(rig)
    run_until_fault(rig, 1.0)
    rig.run(20, motion)
    seen = rig.all_frames()
    rig.bridge.close()
    traced = decode_trace(read_trace(str(path)))
    sniffed = decode_trace(seen)
    host = [f for f in traced if f.arbitration_id in HOST_IDS]
    bench = [f for f in traced if f.arbitration_id not in HOST_IDS]
    assert {f.direction for f in host} == {'tx'} and {f.direction for f in bench} == {'rx'}
    assert _signature(host) == _signature([f for f in sniffed if f.arbitration_id in HOST_IDS])
    assert _signature(bench) == _signature([f for f in sniffed
                                            if f.arbitration_id not in HOST_IDS])
    info = summary(traced)
    assert info['rejected'].get('bad_crc', 0) == rig.emulator.injected['tx_bad_crc'] > 0, info
    # the SAFE_STOP commands after the fault are in the trace
    assert host[-1].signals['CmdMode'] == CmdMode.SAFE_STOP


def test_trace_replayed_into_a_bridge(make_rig: Callable[..., LockstepRig],
                                      tmp_path: Path) -> None:
    """The bench side of a recorded run, replayed onto a bus, is what a fresh bridge receives."""
    path = tmp_path / 'run.log'
    rig = make_rig(bridge={'trace': {'path': str(path)}})
    start(rig)
    rig.run(300, motion)
    rig.close()
    frames = read_trace(str(path))
    bench = [m for m in frames if m.arbitration_id not in HOST_IDS]
    last_fb1 = [f for f in decode_trace(bench) if f.name == 'BENCH_FB1'][-1]
    settings = can_test_settings('replay')
    with BenchBridge(merge(BRIDGE, {'can': settings})) as bridge, \
            can.Bus(interface=settings['interface'], channel=settings['channel']) as bus:
        assert replay(bench, bus) == len(bench)
        assert bridge.wait_for_rx(len(bench), 2.0)
        bridge.update(0.0, 0.0, 0.0)
        st = bridge.status()
    assert st['can']['frames'] == st['can']['accepted'] == len(bench)
    assert st['force_n'] == last_fb1.signals['MeasForce']
    assert st['stroke_m'] == last_fb1.signals['MeasStroke']


def test_bad_trace_path_is_a_clear_error(tmp_path: Path) -> None:
    from panto_ros.errors import BenchInitializationError
    settings = can_test_settings('badtrace')
    with pytest.raises(BenchInitializationError, match=r"CAN trace .*run\.xyz"):
        BenchBridge(merge(BRIDGE, {'can': settings, 'trace': {'path': str(tmp_path / 'run.xyz')}}))
    with pytest.raises(BenchInitializationError, match='no such file'):
        read_trace(str(tmp_path / 'missing.log'))
