"""Bridge and emulator on a CAN bus, in lock-step (virtual bus by default).

The same module runs on SocketCAN::

    PANTO_CAN_INTERFACE=socketcan PANTO_CAN_CHANNEL=vcan0 pytest -m can_bus test/test_bench_bus.py

(two sockets on one interface see each other's frames; a socket does not receive its own, which
is what the lock-step frame accounting assumes).  Every test inspects the frames a sniffer saw
on the bus, and an autouse fixture fails a test that leaves a bus open.
"""
from __future__ import annotations

import math
import threading
from typing import Any, Callable, Iterator

import can
import pytest

from panto_ros.bench.bridge import BenchBridge, BridgeState
from panto_ros.bench.canio import run_periodic
from panto_ros.bench.codec import (
    CAN_ERR_BUSOFF, CAN_ERR_RESTARTED, BenchCodec, BenchState, CmdMode, frame_crc,
)
from panto_ros.bench.testing import (
    LockstepRig, bus_leak_guard, can_test_settings, rig_factory,
)
from panto_ros.errors import (
    BenchInitializationError, BenchOperationError, BenchTimeoutError, ParameterError,
)

pytestmark = pytest.mark.can_bus

DT = 0.001
#: Fast-running defaults for the tests (everything else: the production defaults).
BRIDGE: dict[str, Any] = {'soft_start': {'duration_s': 0.05},
                           'delay': {'window_s': 0.3, 'range_s': 0.1}}
EMULATOR: dict[str, Any] = {'damper': {'backend': 'builtin', 'model': 'bilinear'},
                            'sensor': {'seed': 7}}
IS_VIRTUAL = can_test_settings()['interface'] == 'virtual'


@pytest.fixture(autouse=True)
def _no_leaked_bus() -> Iterator[None]:
    with bus_leak_guard():
        yield


@pytest.fixture
def make_rig(request: pytest.FixtureRequest) -> Iterator[Callable[..., LockstepRig]]:
    with rig_factory(request.node.name[:24], BRIDGE, EMULATOR) as make:
        yield make


def multisine(t: float, scale: float = 1.0, offset: float = 0.0) -> tuple[float, float]:
    """Target stroke [m] and velocity [m/s]: three sines 1.3, 4.7 and 11.3 Hz."""
    comps = ((0.010, 1.3, 0.0), (0.004, 4.7, 0.3), (0.0015, 11.3, 0.9))
    s = offset + scale * sum(a * math.sin(2 * math.pi * f * t + ph) for a, f, ph in comps)
    v = scale * sum(a * 2 * math.pi * f * math.cos(2 * math.pi * f * t + ph) for a, f, ph in comps)
    return s, v


def start(rig: LockstepRig, idle_ticks: int = 30) -> None:
    """Exchange frames while INACTIVE, then activate at the current tick."""
    rig.run(idle_ticks)
    assert rig.bridge.status()['bench_state'] == 'IDLE'
    rig.bridge.activate(rig.t)


def host_commands(rig: LockstepRig) -> list[tuple[can.Message, dict[str, Any], int]]:
    """Every HOST_CMD on the bus, decoded strictly (raises on a bad one)."""
    codec = rig.bridge.codec
    out = []
    for msg in rig.all_frames():
        if msg.arbitration_id == 0x100 and not msg.is_extended_id and msg.dlc == 8:
            frame = codec.decode(0x100, bytes(msg.data))
            out.append((msg, frame.signals, frame.counter))
    return out


def assert_commands_sane(rig: LockstepRig, cmds: list[tuple[can.Message, dict[str, Any], int]],
                         ) -> None:
    """Counters consecutive; |stroke|, |velocity|, slew and acceleration within the limits.

    Slew is checked into every ACTIVE frame (so also IDLE -> ACTIVE: no jump at activation).
    """
    p = rig.bridge.p
    res_s, res_v = 2.5e-6, 5e-5
    prev = None
    for _msg, sig, counter in cmds:
        assert abs(sig['CmdStroke']) <= p['limits.stroke_m'] + res_s
        assert abs(sig['CmdVelocity']) <= p['limits.velocity_m_s'] + res_v
        assert sig['CmdForceLimit'] == 18000
        if prev is not None:
            assert counter == (prev[2] + 1) % 16
            if sig['CmdMode'] == CmdMode.ACTIVE:  # (IDLE targets are ignored by the bench)
                ds = abs(sig['CmdStroke'] - prev[1]['CmdStroke'])
                assert ds <= p['limits.velocity_m_s'] * DT + res_s
            if sig['CmdMode'] == prev[1]['CmdMode'] == CmdMode.ACTIVE:
                dv = abs(sig['CmdVelocity'] - prev[1]['CmdVelocity'])
                assert dv <= p['limits.acceleration_m_s2'] * DT + res_v
        prev = (None, sig, counter)


# ---- round trip --------------------------------------------------------------------------------

def test_round_trip_and_scaling_through_the_bus(make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig(emulator={'actuator': {'initial_stroke_m': 0.0123456},
                             'sensor': {'force_noise_std_n': 0.0}})
    rig.run(20)
    bridge, emu = rig.bridge, rig.emulator
    force = bridge.force
    assert force is not None and force.valid
    assert force.stroke_m == pytest.approx(0.0123456, abs=2.5e-6)
    assert force.force_n == 0.0 and force.velocity_m_s == 0.0
    assert force.t_s == pytest.approx(rig.t0 + 19 * DT)  # host clock, not the emulator's
    status = bridge.status()
    assert status['bench_state'] == 'IDLE' and status['state'] == 'inactive'
    assert status['heartbeat_age_s'] < 0.1 and status['link_latency_s'] == pytest.approx(DT)
    # while INACTIVE every command is IDLE at the measured stroke, 0 m/s
    cmds = host_commands(rig)
    assert len(cmds) == 20
    assert all(sig['CmdMode'] == CmdMode.IDLE and sig['CmdVelocity'] == 0.0 for _, sig, _ in cmds)
    assert cmds[-1][1]['CmdStroke'] == pytest.approx(0.0123456, abs=2.5e-6)

    # in motion: what the bridge publishes is what the bench measured, one cycle later
    bridge.activate(rig.t)
    seen = []
    for _ in range(250):
        s, v = multisine(rig.t, offset=0.0123456)
        rig.tick(s, v)
        seen.append((emu.measured_force_n, emu.stroke_m, emu.velocity_m_s))
        if len(seen) >= 2:
            f_exp, s_exp, v_exp = seen[-2]
            f = bridge.force
            assert f.force_n == pytest.approx(f_exp, abs=0.3125 + 1e-9)
            assert f.stroke_m == pytest.approx(s_exp, abs=1.25e-6 + 1e-6)
            assert f.velocity_m_s == pytest.approx(v_exp, abs=2.5e-5 + 1e-9)
    # tension positive: the damper resists extension with a pulling force
    pairs = [(f, v) for f, _, v in seen[100:] if abs(v) > 0.02]
    assert pairs and all(math.copysign(1.0, f) == math.copysign(1.0, v) for f, v in pairs)
    assert bridge.state == BridgeState.ACTIVE and bridge.faults == []


# ---- watchdogs ---------------------------------------------------------------------------------

def test_stale_commands_stop_the_emulator_within_its_watchdog_time(
        make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig()
    emu = rig.emulator
    start(rig)
    rig.run(150, lambda t: multisine(t, scale=2.0))
    assert emu.state == BenchState.ACTIVE
    timeout = emu.p['watchdog.command_timeout_s']
    steps = 0
    while emu.state == BenchState.ACTIVE:
        rig.tick(run_bridge=False)  # the host stops sending
        steps += 1
        assert steps <= 100
    # last command consumed one step before the first silent one; trips at age > timeout
    assert steps * DT == pytest.approx(timeout + DT, abs=1e-9)
    assert emu.state == BenchState.SAFE_STOP and 'FltCmdTimeout' in emu.faults
    v0 = abs(emu.velocity_m_s)
    stop_time = v0 / emu.p['actuator.safe_stop_decel_m_s2'] + 0.05
    rig.run(int(stop_time / DT) + 1, run_bridge=False)
    assert abs(emu.velocity_m_s) < 1e-4
    held = emu.stroke_m
    rig.run(50, run_bridge=False)
    assert emu.stroke_m == pytest.approx(held, abs=1e-6)
    # the host resumes: it sees the long gap and the bench fault, and commands SAFE_STOP
    cmd = rig.tick(0.0, 0.0)
    assert cmd.mode == CmdMode.SAFE_STOP and rig.bridge.state == BridgeState.SAFE_STOP
    assert rig.bridge.faults == ['cycle_overrun']  # the first cause; the bench's in status
    rig.run(20)
    status = rig.bridge.status()
    assert 'FltCmdTimeout' in status['bench_faults'] and status['bench_state'] == 'SAFE_STOP'


def test_stale_feedback_latches_the_bridge_fault_within_its_watchdog_time(
        make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig()
    bridge = rig.bridge
    start(rig)
    rig.run(100, multisine)
    assert bridge.state == BridgeState.ACTIVE
    last_active = bridge.last_command
    timeout = bridge.p['watchdog.feedback_timeout_s']
    n_before = len(host_commands(rig))
    cycles = 0
    while bridge.state == BridgeState.ACTIVE:
        s, v = multisine(rig.t)
        cmd = rig.tick(s, v, run_emulator=False)  # the bench goes silent
        cycles += 1
        assert cycles <= 50
        if cmd.mode == CmdMode.ACTIVE:
            last_active = cmd
    # latched in the first cycle whose feedback age exceeds the timeout, and that cycle's
    # frame is already SAFE_STOP
    assert cmd.mode == CmdMode.SAFE_STOP
    assert cmd.t_s - bridge.force.t_s == pytest.approx(timeout + DT, abs=1e-9)
    assert bridge.faults == ['feedback_timeout']
    assert bridge.force is not None and not bridge.force.valid
    rig.run(30, multisine, run_emulator=False)
    after = host_commands(rig)[n_before + cycles - 1:]
    assert len(after) == 31
    for _, sig, _ in after:
        assert sig['CmdMode'] == CmdMode.SAFE_STOP and sig['CmdVelocity'] == 0.0
        assert sig['CmdStroke'] == pytest.approx(last_active.stroke_m, abs=1.25e-6)
    with pytest.raises(BenchTimeoutError):
        bridge.reset_fault(rig.t)  # still stale


def test_missing_bench_heartbeat_latches_the_bridge(make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig(bridge={'watchdog': {'heartbeat_timeout_s': 0.25}},
                   emulator={'timing': {'heartbeat_period_s': 10.0}})  # one at start only
    bridge = rig.bridge
    start(rig)
    timeout = bridge.p['watchdog.heartbeat_timeout_s']
    rig.run_until(lambda: bridge.state == BridgeState.SAFE_STOP, 1000, multisine)
    assert bridge.faults == ['heartbeat_timeout']
    assert bridge.status()['heartbeat_age_s'] == pytest.approx(timeout + DT, abs=1e-9)


def test_deactivate_is_a_controlled_stop_without_fault(
        make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig()
    bridge, emu = rig.bridge, rig.emulator
    start(rig)
    rig.run(150, lambda t: multisine(t, scale=3.0))
    bridge.deactivate()
    cmd = rig.tick(*multisine(rig.t, scale=3.0))
    assert cmd.mode == CmdMode.IDLE and bridge.state == BridgeState.INACTIVE
    assert emu.state == BenchState.IDLE
    rig.run(int(abs(emu.velocity_m_s) / emu.p['actuator.safe_stop_decel_m_s2'] / DT) + 60)
    assert abs(emu.velocity_m_s) < 1e-4 and not emu.faults and bridge.faults == []
    bridge.activate(rig.t)  # straight back in, soft start from where it stopped
    rig.run(20, multisine)
    assert bridge.state == BridgeState.RAMP and emu.state == BenchState.ACTIVE


# ---- link faults -------------------------------------------------------------------------------

def test_dropped_corrupted_and_jumped_frames_are_counted_and_no_bad_command_is_sent(
        make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig(emulator={'inject': {
        'tx_drop_probability': 0.01, 'tx_crc_error_probability': 0.01,
        'tx_counter_jump_probability': 0.01, 'rx_drop_probability': 0.01, 'seed': 3}})
    bridge, emu = rig.bridge, rig.emulator
    start(rig)
    rig.run(2000, multisine)
    inj = emu.injected
    assert min(inj.values()) >= 10, inj  # every kind of fault happened, about 1 %
    can_status = bridge.status()['can']
    assert can_status['bad_crc'] == inj['tx_bad_crc']
    assert can_status['counter_jump'] == inj['tx_counter_jump']
    assert can_status['lost_frames'] == inj['tx_dropped'] + inj['tx_bad_crc']
    assert can_status['counter_repeat'] == can_status['wrong_length'] == 0
    assert emu.cmd_lost == inj['rx_dropped'] and emu.cmd_rejects == 0
    rig.run(20, multisine)  # one more FB2 carries the bench's counters
    assert bridge.status()['bench_cmd_lost'] == emu.cmd_lost
    # isolated 1 % faults do not stop the test ...
    assert bridge.state == BridgeState.ACTIVE and bridge.faults == []
    assert emu.state == BenchState.ACTIVE and not emu.faults
    assert bridge.status()['delay_valid']
    # ... and no bad command was ever sent: inspect every HOST_CMD on the bus
    cmds = host_commands(rig)
    assert len(cmds) == bridge.cycles
    assert_commands_sane(rig, cmds)
    modes = [sig['CmdMode'] for _, sig, _ in cmds]
    first_active = modes.index(CmdMode.ACTIVE)
    assert set(modes[:first_active]) == {CmdMode.IDLE}
    assert set(modes[first_active:]) == {CmdMode.ACTIVE}


def test_forged_and_malformed_frames_never_become_commands(
        make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig(bridge={'limits': {'force_n': 15000.0}})
    bridge, emu = rig.bridge, rig.emulator
    codec: BenchCodec = bridge.codec
    start(rig)
    rig.run(100, multisine)
    last_cmd = [m for m in rig.all_frames() if m.arbitration_id == 0x100][-1]
    bad_cmd = bytearray(codec.encode('HOST_CMD', {'CmdStroke': 0.05, 'CmdVelocity': 1.0,
                                                  'CmdMode': 1, 'CmdForceLimit': 20000}, 0))
    bad_cmd[7] ^= 0xFF
    raw = bytearray(8)
    raw[0:2] = (32767).to_bytes(2, 'little', signed=True)  # 0.0819 m: beyond the DBC range
    raw[4], raw[6] = 1, 5
    raw[7] = frame_crc(0x100, raw)
    to_bench = [
        (0x100, bytes(last_cmd.data), {}),                  # replay of the last: repeat
        (0x100, bytes(bad_cmd), {}),                        # bad CRC
        (0x100, bytes(last_cmd.data[:7]), {}),              # wrong length
        (0x100, bytes(last_cmd.data), {'is_extended_id': True}),
        (0x100, bytes(raw), {}),                            # out of range, valid CRC
    ]
    fb1 = bytearray(codec.encode('BENCH_FB1', {'MeasForce': 19999.0, 'MeasStroke': 0.05,
                                               'MeasVelocity': 1.5, 'BenchState': 2,
                                               'FaultActive': 0}, 0))
    fb1[7] ^= 0x01
    to_host = [(0x180, bytes(fb1), {}), (0x123, bytes(8), {}), (0x181, b'\x00', {})]
    for frame_id, data, flags in to_bench + to_host:
        rig.inject(frame_id, data, **flags)
        s, v = multisine(rig.t)
        rig.tick(s, v)
    rig.run(50, multisine)
    # the bench rejected every forged command and kept tracking the host (both sides see all
    # frames; the CRC is checked before whether the frame is meant for the receiver)
    assert emu.cmd_rejects == len(to_bench)
    expected = {'bad_crc': 2, 'counter_repeat': 1, 'wrong_length': 2, 'extended_id': 1,
                'out_of_range': 1, 'unknown_id': 1, 'unexpected_id': 0}
    assert {k: emu.monitor.counts[k] for k in expected} == expected
    assert emu.state == BenchState.ACTIVE and not emu.faults
    target, _ = multisine(rig.t)
    assert abs(emu.stroke_m - target) < 0.003  # nowhere near the forged 0.05 m
    # the host ignored the forged 20 kN feedback (it would have tripped the force limit)
    c = bridge.status()['can']
    expected = {'bad_crc': 2, 'counter_repeat': 0, 'wrong_length': 2, 'extended_id': 1,
                'out_of_range': 1, 'unknown_id': 1, 'unexpected_id': 1}
    assert {k: c[k] for k in expected} == expected
    assert bridge.state == BridgeState.ACTIVE and bridge.faults == []
    assert abs(bridge.force.force_n) < 5000.0


# ---- invalid input -----------------------------------------------------------------------------

@pytest.mark.parametrize('bad', [(math.nan, 0.1), (0.01, math.inf), (0.01, -math.inf),
                                 (0.5, 0.0), (0.01, 40.0)],
                         ids=['nan-stroke', 'inf-velocity', '-inf-velocity', 'stroke-0.5m',
                              'velocity-40'])
def test_invalid_input_commands_safe_stop_without_derived_content(
        make_rig: Callable[..., LockstepRig], bad: tuple[float, float]) -> None:
    rig = make_rig()
    bridge, emu = rig.bridge, rig.emulator
    start(rig)
    rig.run(100, multisine)
    before = bridge.last_command
    assert before.mode == CmdMode.ACTIVE and bridge.state == BridgeState.ACTIVE
    n_before = len(host_commands(rig))
    cmd = rig.tick(*bad)
    assert cmd.mode == CmdMode.SAFE_STOP and cmd.velocity_m_s == 0.0
    assert cmd.stroke_m == before.stroke_m
    assert bridge.faults == ['input_invalid'] and bridge.state == BridgeState.SAFE_STOP
    rig.run(60, multisine)  # valid input again: the fault stays latched
    after = host_commands(rig)[n_before:]
    assert len(after) == 61
    for _, sig, _ in after:
        assert sig['CmdMode'] == CmdMode.SAFE_STOP and sig['CmdVelocity'] == 0.0
        assert sig['CmdStroke'] == pytest.approx(before.stroke_m, abs=1.25e-6)
    assert emu.state == BenchState.SAFE_STOP and emu.faults == {'FltHostRequest'}
    assert abs(emu.velocity_m_s) < 0.05
    if not math.isnan(bad[0]):
        return

    # recovery: reset, the bench acknowledges after its IDLE count, a new soft start
    bridge.reset_fault(rig.t)
    rig.run_until(lambda: emu.state == BenchState.IDLE, 50)
    rig.run(15)
    assert bridge.status()['bench_faults'] == [] and bridge.status()['bench_state'] == 'IDLE'
    bridge.activate(rig.t)
    rig.run(100, multisine)
    assert bridge.state == BridgeState.ACTIVE and emu.state == BenchState.ACTIVE


def test_force_limit_latches_safe_stop(make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig(bridge={'limits': {'force_n': 600.0}},
                   emulator={'damper': {'model': 'linear', 'params': {'damping_n_s_m': 9500.0}}})
    bridge = rig.bridge
    start(rig)
    ticks = rig.run_until(lambda: bridge.state != BridgeState.RAMP
                          and bridge.state != BridgeState.ACTIVE, 1500, multisine)
    assert ticks < 1500
    assert bridge.faults == ['force_limit'] and bridge.state == BridgeState.SAFE_STOP
    assert abs(bridge.force.force_n) > 600.0
    cmds = host_commands(rig)
    assert cmds[-1][1]['CmdMode'] == CmdMode.SAFE_STOP
    assert all(sig['CmdForceLimit'] == 600 for _, sig, _ in cmds)


# ---- e-stop ------------------------------------------------------------------------------------

def test_estop_from_the_host_stops_everything(make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig()
    bridge, emu = rig.bridge, rig.emulator
    start(rig)
    rig.run(150, lambda t: multisine(t, scale=3.0))
    n_before = len(host_commands(rig))
    thread = threading.Thread(target=bridge.trigger_estop)  # e.g. a ROS service callback
    thread.start()
    thread.join()
    rig.tick(*multisine(rig.t, scale=3.0))
    assert emu.state == BenchState.ESTOP and 'FltEstop' in emu.faults
    assert bridge.state == BridgeState.ESTOP and bridge.faults[0] == 'host_estop'
    v0 = abs(emu.velocity_m_s)
    rig.run(int((v0 / emu.p['actuator.estop_decel_m_s2'] + 0.05) / DT),
            lambda t: multisine(t, scale=3.0))
    assert abs(emu.velocity_m_s) < 1e-4
    frames = rig.all_frames()
    assert sum(1 for m in frames if m.arbitration_id == 0x010) == 3  # burst of 3 HOST_ESTOP
    assert sum(1 for m in frames if m.arbitration_id == 0x011) == 3  # bench acknowledges
    after = host_commands(rig)[n_before:]
    assert after and all(sig['CmdMode'] == CmdMode.SAFE_STOP for _, sig, _ in after)
    assert 'bench_estop' in bridge.faults

    with pytest.raises(BenchOperationError, match='estop'):
        bridge.activate(rig.t)
    bridge.reset_fault(rig.t)  # host side released ...
    rig.run(20)
    with pytest.raises(BenchOperationError, match='ESTOP'):
        bridge.activate(rig.t)  # ... but the bench needs its local reset
    emu.reset_estop()
    rig.run_until(lambda: emu.state == BenchState.IDLE, 50)
    rig.run(15)
    bridge.activate(rig.t)
    rig.run(100, multisine)
    assert bridge.state == BridgeState.ACTIVE and emu.state == BenchState.ACTIVE


def test_estop_at_the_bench_latches_the_bridge(make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig()
    bridge, emu = rig.bridge, rig.emulator
    start(rig)
    rig.run(100, multisine)
    emu.trigger_estop()
    rig.run(3, multisine)
    assert emu.state == BenchState.ESTOP
    assert bridge.state == BridgeState.ESTOP and bridge.faults[0] == 'bench_estop'
    assert host_commands(rig)[-1][1]['CmdMode'] == CmdMode.SAFE_STOP


# ---- soft start --------------------------------------------------------------------------------

def test_soft_start_begins_at_the_measured_position(make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig(bridge={'soft_start': {'duration_s': 0.3}},
                   emulator={'actuator': {'initial_stroke_m': 0.03}})
    bridge, emu = rig.bridge, rig.emulator

    def target(t: float) -> tuple[float, float]:
        w = 2 * math.pi * 2.0
        return -0.01 + 0.005 * math.sin(w * t), 0.005 * w * math.cos(w * t)

    rig.run(30, target)
    measured = bridge.force.stroke_m
    assert measured == pytest.approx(0.03, abs=2e-6)
    t_act = rig.t
    bridge.activate(t_act)
    rig.run(450, target)
    cmds = [c for c in rig.commands if c.mode == CmdMode.ACTIVE]
    assert cmds[0].t_s == t_act
    assert cmds[0].stroke_m == measured and cmds[0].velocity_m_s == 0.0
    assert emu.state == BenchState.ACTIVE and not emu.faults  # within the activation window
    for a, b in zip(cmds, cmds[1:]):
        assert abs(b.stroke_m - a.stroke_m) <= 1.5 * DT + 1e-12
    for c in cmds:
        s, v = target(c.t_s)
        if c.t_s >= t_act + 0.3 - 1e-9:
            assert c.stroke_m == pytest.approx(s, abs=1e-12)
            assert c.velocity_m_s == pytest.approx(v, abs=1e-12)
    assert bridge.clamp_counts == {'stroke': 0, 'velocity': 0, 'slew': 0, 'accel': 0}
    assert_commands_sane(rig, host_commands(rig))


def test_bench_refuses_activation_away_from_its_position(
        make_rig: Callable[..., LockstepRig]) -> None:
    """An ACTIVE command 20 mm from the actuator is refused (FltActivation), never followed."""
    rig = make_rig()
    emu, codec = rig.emulator, rig.bridge.codec
    rig.run(5, run_bridge=False)
    for k in range(5):
        data = codec.encode('HOST_CMD', {'CmdStroke': 0.02, 'CmdVelocity': 0.0, 'CmdMode': 1,
                                         'CmdForceLimit': 18000}, counter=k)
        rig.inject(0x100, data)
        rig.tick(run_bridge=False)
    assert emu.state == BenchState.SAFE_STOP and emu.faults == {'FltActivation'}
    assert abs(emu.stroke_m) < 1e-6


def test_activation_preconditions(make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig()
    bridge, codec = rig.bridge, rig.bridge.codec
    with pytest.raises(BenchTimeoutError, match='BENCH_FB1'):
        bridge.activate(rig.t)  # nothing received yet
    # a "bench" that speaks protocol version 2 (the emulator stays silent)
    fb1 = {'MeasForce': 0.0, 'MeasStroke': 0.0, 'MeasVelocity': 0.0, 'BenchState': 1,
           'FaultActive': 0}
    for k in range(3):
        rig.inject(0x180, codec.encode('BENCH_FB1', fb1, counter=k))
        rig.inject(0x701, codec.encode('BENCH_HEARTBEAT', {
            'BenchProtocolVersion': 2, 'BenchHbState': 1, 'BenchUptime': 1.0}, counter=k))
        rig.tick(run_emulator=False)
    assert bridge.faults == ['protocol_mismatch'] and bridge.state == BridgeState.SAFE_STOP
    with pytest.raises(BenchOperationError):
        bridge.activate(rig.t)


def test_configuration_errors_open_no_bus() -> None:
    bridge = BenchBridge()
    with pytest.raises(BenchOperationError, match='not configured'):
        bridge.update(0.0, 0.0, 0.0)
    with pytest.raises(ParameterError, match='feedback_timeout_s'):
        bridge.configure({'watchdog': {'feedback_timeout_s': 0.001}})
    with pytest.raises(BenchInitializationError, match='no_such_interface'):
        bridge.configure({'can': {'interface': 'no_such_interface', 'channel': 'x'}})
    assert bridge.status() == {'state': 'unconfigured', 'faults': []}
    bridge.close()
    bridge.close()


# ---- delay -------------------------------------------------------------------------------------

def _measure_delay(make_rig: Callable[..., LockstepRig], delay: float,
                   bridge: dict[str, Any] | None = None) -> tuple[float, LockstepRig]:
    rig = make_rig(bridge=bridge, emulator={'actuator': {'transport_delay_s': delay}})
    start(rig)
    rig.run(int(0.05 / DT) + int(0.3 / DT) + 120, multisine)
    est = rig.bridge.delay_estimate
    assert est.valid and est.correlation > 0.999, est
    return est.delay_s, rig


def test_delay_measurement_recovers_the_emulated_delay(
        make_rig: Callable[..., LockstepRig]) -> None:
    """Accuracy: within 0.25 ms of the model, within 0.1 ms for the emulated 3 ms alone."""
    results = {}
    for delay in (0.0, 0.003):
        measured, rig = _measure_delay(make_rig, delay)
        act = rig.emulator.actuator
        # transport delay + zero-order hold (half a step) + actuator phase delay 2 zeta / w
        expected = delay + DT / 2 + act.group_delay_s
        assert measured == pytest.approx(expected, abs=0.25e-3), (delay, measured, expected)
        status = rig.bridge.status()
        assert status['delay_valid'] and status['delay_s'] == measured
        assert status['link_latency_s'] == pytest.approx(DT)  # counter echo: one cycle
        results[delay] = measured
        rig.close()
    assert results[0.003] - results[0.0] == pytest.approx(0.003, abs=0.1e-3)


def test_forward_prediction_compensates_the_measured_delay(
        make_rig: Callable[..., LockstepRig]) -> None:
    """With prediction over the measured delay the damper follows the target in time."""
    w = 2 * math.pi * 1.7

    def sine(t: float) -> tuple[float, float]:
        return 0.01 * math.sin(w * t), 0.01 * w * math.cos(w * t)

    errors = {}
    for enabled in (False, True):
        rig = make_rig(bridge={'compensation': {'enabled': enabled, 'delay_rate_s_per_s': 0.05}},
                       emulator={'actuator': {'transport_delay_s': 0.003}})
        start(rig)
        rig.run(550, sine)
        sq = []
        for _ in range(300):
            rig.tick(*sine(rig.t))
            f = rig.bridge.force  # measured stroke vs the target at the same host time
            sq.append((f.stroke_m - sine(f.t_s)[0]) ** 2)
        errors[enabled] = math.sqrt(sum(sq) / len(sq))
        status = rig.bridge.status()
        assert status['compensation_enabled'] == enabled
        if enabled:
            assert status['compensation_delay_s'] == pytest.approx(status['delay_s'], abs=0.2e-3)
        assert rig.bridge.state == BridgeState.ACTIVE
        rig.close()
    # uncompensated: ~ amplitude * w * 6.3 ms = 0.67 mm RMS; compensated: a few micrometres
    assert errors[True] < 0.1 * errors[False], errors


def test_compensation_is_capped_at_its_max_delay(make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig(bridge={'compensation': {'enabled': True, 'max_delay_s': 0.004,
                                            'delay_rate_s_per_s': 0.05}},
                   emulator={'actuator': {'transport_delay_s': 0.003}})
    start(rig)
    rig.run(600, multisine)
    status = rig.bridge.status()
    assert status['delay_s'] > 0.006
    assert status['compensation_delay_s'] == 0.004


# ---- bus health --------------------------------------------------------------------------------

def _send_error_frame(rig: LockstepRig, error_class: int) -> None:
    """Inject a SocketCAN-style error frame (virtual bus only) and wait until it is queued."""
    injector = rig._injector
    injector.bus.send(can.Message(arbitration_id=error_class, is_error_frame=True,
                                  is_extended_id=False, data=bytes(8)))
    injector.tx_frames += 1
    expected = rig.emulator.tx_frame_count + injector.tx_frames
    assert rig.bridge.wait_for_rx(expected, 2.0)


@pytest.mark.skipif(not IS_VIRTUAL, reason='error frames cannot be injected from user space')
def test_bus_off_is_counted_latched_and_blocks_reset(make_rig: Callable[..., LockstepRig]) -> None:
    rig = make_rig()
    bridge = rig.bridge
    start(rig)
    rig.run(50, multisine)
    _send_error_frame(rig, CAN_ERR_BUSOFF)
    cmd = rig.tick(*multisine(rig.t))
    assert cmd.mode == CmdMode.SAFE_STOP
    assert 'bus_off' in bridge.faults and bridge.state == BridgeState.SAFE_STOP
    status = bridge.status()
    assert status['can']['bus_off'] == 1 and status['can']['error_frames'] == 1
    rig.run(3, multisine)
    _send_error_frame(rig, CAN_ERR_BUSOFF)  # controller off again: no reset
    with pytest.raises(BenchOperationError, match='bus-off'):
        bridge.reset_fault(rig.t)
    assert bridge.status()['can']['bus_state'] == 'bus_off'
    _send_error_frame(rig, CAN_ERR_RESTARTED)
    bridge.reset_fault(rig.t)
    assert bridge.state == BridgeState.INACTIVE
    assert bridge.status()['can']['restarted'] == 1


# ---- real time ---------------------------------------------------------------------------------

def test_realtime_loops_exchange_frames(make_rig: Callable[..., LockstepRig]) -> None:
    """Emulator ``run()`` and a host loop on wall-clock deadlines exchange valid frames.

    Tolerant by design (slow CI machines, TCG-emulated guests): it runs until 50 frames went
    each way, for at most 10 s, and checks only that nothing was rejected.
    """
    rig = make_rig()
    bridge, emu = rig.bridge, rig.emulator
    stop_bench, stop_host = threading.Event(), threading.Event()
    result = {}

    def bench() -> None:
        result['stats'] = emu.run(stop_bench, duration_s=10.0)

    def host_step(now: float) -> None:
        bridge.update(now, 0.0, 0.0)
        if bridge.status()['can']['accepted'] >= 50 and emu.commands_received >= 50:
            stop_host.set()

    thread = threading.Thread(target=bench)
    thread.start()
    try:
        host = run_periodic(host_step, DT, stop_host, duration_s=10.0)
    finally:
        stop_bench.set()
        thread.join()
    assert stop_host.is_set(), 'frames did not flow both ways within 10 s'
    assert host.cycles > 0 and result['stats'].cycles > 0
    assert emu.cmd_rejects == 0 and bridge.status()['can']['bad_crc'] == 0
    assert bridge.status()['can']['rx_thread_errors'] == 0


def test_bus_leak_guard_detects_a_leaked_bus() -> None:
    settings = can_test_settings('leak')
    with pytest.raises(AssertionError, match='left open'):
        with bus_leak_guard():
            can.Bus(interface=settings['interface'], channel=settings['channel'],
                    ignore_config=True)


# ---- the project's damper model inside the emulator --------------------------------------------

def test_emulator_with_the_project_damper_model(make_rig: Callable[..., LockstepRig]) -> None:
    pytest.importorskip('yaml')
    try:
        import panto_ros.model.damper  # noqa: F401
    except ImportError as err:  # e.g. numpy missing: the other tests use the builtin damper
        pytest.skip(f'project damper model not importable: {err}')
    rig = make_rig(emulator={'damper': {'backend': 'model', 'model': 'linear',
                                        'overrides': {'damper.C_lin': 5000.0}},
                             'sensor': {'force_noise_std_n': 0.0}})
    bridge = rig.bridge
    start(rig)
    rig.run(200, multisine)
    f = bridge.force
    assert f.force_n == pytest.approx(5000.0 * f.velocity_m_s, abs=0.625 + 5000 * 5e-5)
