"""Bench protocol: DBC, CRC-8, alive counters, strict encode, defensive decode (no bus)."""
from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from panto_ros.bench.codec import (
    CAN_ERR_BUSOFF, CAN_ERR_RESTARTED, FRAME_LENGTH, PROTOCOL_VERSION, BenchCodec, CmdMode,
    FrameError, FrameFault, RxMonitor, SequenceChecker, TxCounters, crc8_sae_j1850, data_id,
    frame_crc,
)
from panto_ros.errors import BenchInitializationError, BenchOperationError

DBC = Path(__file__).resolve().parents[1] / 'config' / 'bench.dbc'

SAMPLES = {
    'HOST_CMD': {'CmdStroke': 0.0123456, 'CmdVelocity': -0.98765, 'CmdMode': int(CmdMode.ACTIVE),
                 'CmdForceLimit': 18000},
    'BENCH_FB1': {'MeasForce': -12345.6, 'MeasStroke': -0.0456789, 'MeasVelocity': 1.23456,
                  'BenchState': 2, 'FaultActive': 0},
    'BENCH_FB2': {'OilTemperature': 43.21, 'FltCmdTimeout': 1, 'FltCmdInvalid': 0,
                  'FltActivation': 0, 'FltEndStop': 1, 'FltForceLimit': 0, 'FltForceSensor': 0,
                  'FltOverTemperature': 0, 'FltEstop': 0, 'FltFollowingError': 0,
                  'FltHostRequest': 1, 'CmdRejectCount': 7, 'CmdLostCount': 255,
                  'CmdAliveEcho': 9},
    'HOST_HEARTBEAT': {'HostProtocolVersion': 1, 'HostState': 3, 'HostUptime': 1234.567},
    'BENCH_HEARTBEAT': {'BenchProtocolVersion': 1, 'BenchHbState': 1, 'BenchUptime': 0.001},
    'HOST_ESTOP': {'HostEstopReason': 1},
    'BENCH_ESTOP': {'BenchEstopReason': 3},
}


@pytest.fixture(scope='module')
def codec() -> BenchCodec:
    return BenchCodec.load(DBC)


def msg(frame_id: int, data: bytes, **flags: object) -> SimpleNamespace:
    """A stand-in for can.Message with the attributes RxMonitor reads."""
    fields = dict(arbitration_id=frame_id, data=bytearray(data), dlc=len(data),
                  is_extended_id=False, is_remote_frame=False, is_error_frame=False, is_fd=False,
                  timestamp=1.5)
    fields.update(flags)
    return SimpleNamespace(**fields)


# ---- CRC ---------------------------------------------------------------------------------------

def test_crc8_sae_j1850_check_value() -> None:
    assert crc8_sae_j1850(b'123456789') == 0x4B
    assert crc8_sae_j1850(b'') == 0x00  # init 0xFF xor 0xFF


def test_data_id_includes_version_and_identifier() -> None:
    assert PROTOCOL_VERSION == 1
    assert data_id(0x100) == 0x0900
    assert data_id(0x010) == 0x0810
    assert frame_crc(0x100, bytes(8)) != frame_crc(0x180, bytes(8))
    payload = bytes(range(3, 11))
    for frame_id in (0x010, 0x100, 0x7FF):
        did = data_id(frame_id)
        assert frame_crc(frame_id, payload) == crc8_sae_j1850(did.to_bytes(2, 'big')
                                                              + payload[:7])


def test_every_single_bit_error_is_detected(codec: BenchCodec) -> None:
    good = codec.encode('HOST_CMD', SAMPLES['HOST_CMD'], counter=5)
    for bit in range(64):
        bad = bytearray(good)
        bad[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(FrameError) as info:
            codec.decode(0x100, bytes(bad))
        assert info.value.fault == FrameFault.BAD_CRC


# ---- DBC ---------------------------------------------------------------------------------------

def test_dbc_is_loaded_once_and_follows_the_conventions(codec: BenchCodec) -> None:
    assert BenchCodec.load(DBC) is codec
    assert BenchCodec.load() is codec  # default location = the source tree's config/bench.dbc
    db = codec.database
    ids = {m.name: m.frame_id for m in db.messages}
    assert ids == {'HOST_ESTOP': 0x010, 'BENCH_ESTOP': 0x011, 'HOST_CMD': 0x100,
                   'BENCH_FB1': 0x180, 'BENCH_FB2': 0x181, 'HOST_HEARTBEAT': 0x700,
                   'BENCH_HEARTBEAT': 0x701}
    for m in db.messages:
        assert m.length == FRAME_LENGTH and not m.is_extended_frame
    assert codec.cycle_time_s('HOST_CMD') == 0.001
    assert codec.cycle_time_s('BENCH_FB1') == 0.001
    assert codec.cycle_time_s('BENCH_FB2') == 0.01
    assert codec.cycle_time_s('HOST_ESTOP') is None
    assert codec.signal_range('HOST_CMD', 'CmdStroke') == (-0.08, 0.08)
    assert codec.signal_range('HOST_CMD', 'CmdVelocity') == (-1.6, 1.6)
    assert codec.signal_range('BENCH_FB1', 'MeasForce') == (-20000.0, 20000.0)


@pytest.mark.parametrize('name', sorted(SAMPLES))
def test_round_trip_and_scaling(codec: BenchCodec, name: str) -> None:
    data = codec.encode(name, SAMPLES[name], counter=11)
    assert len(data) == 8
    frame = codec.decode(codec.frame_id(name), data, timestamp=2.0)
    assert frame.name == name and frame.counter == 11 and frame.timestamp == 2.0
    assert set(frame.signals) == set(SAMPLES[name])
    for key, value in SAMPLES[name].items():
        resolution = codec.signal_scale(name, key)
        assert frame.signals[key] == pytest.approx(value, abs=resolution / 2 + 1e-12), key


def test_scaling_resolution_of_the_motion_signals(codec: BenchCodec) -> None:
    assert codec.signal_scale('HOST_CMD', 'CmdStroke') == 2.5e-6
    assert codec.signal_scale('HOST_CMD', 'CmdVelocity') == 5e-5
    assert codec.signal_scale('BENCH_FB1', 'MeasForce') == 0.625
    # little endian int16 in bytes 0-1: 0.01 m = 4000 counts = 0x0FA0
    data = codec.encode('HOST_CMD', dict(SAMPLES['HOST_CMD'], CmdStroke=0.01), counter=0)
    assert data[0:2] == (4000).to_bytes(2, 'little', signed=True)
    data = codec.encode('HOST_CMD', dict(SAMPLES['HOST_CMD'], CmdStroke=-0.08), counter=0)
    assert int.from_bytes(data[0:2], 'little', signed=True) == -32000
    assert data[6] & 0x0F == 0 and data[7] == frame_crc(0x100, data)


# ---- encode refusals -----------------------------------------------------------------------------

@pytest.mark.parametrize('value, fault', [
    (math.nan, FrameFault.NOT_FINITE), (math.inf, FrameFault.NOT_FINITE),
    (-math.inf, FrameFault.NOT_FINITE), (0.0801, FrameFault.OUT_OF_RANGE),
    (-0.09, FrameFault.OUT_OF_RANGE)])
def test_encode_refuses_bad_values(codec: BenchCodec, value: float, fault: FrameFault) -> None:
    with pytest.raises(FrameError) as info:
        codec.encode('HOST_CMD', dict(SAMPLES['HOST_CMD'], CmdStroke=value), counter=0)
    assert info.value.fault == fault
    assert isinstance(info.value, BenchOperationError)
    assert 'CmdStroke' in str(info.value)


def test_encode_refuses_missing_unknown_and_bad_enum(codec: BenchCodec) -> None:
    missing = dict(SAMPLES['HOST_CMD'])
    del missing['CmdMode']
    with pytest.raises(FrameError, match='encode'):
        codec.encode('HOST_CMD', missing, counter=0)
    with pytest.raises(FrameError, match='encode'):
        codec.encode('HOST_CMD', dict(SAMPLES['HOST_CMD'], Bogus=1), counter=0)
    with pytest.raises(FrameError) as info:
        codec.encode('HOST_CMD', dict(SAMPLES['HOST_CMD'], CmdMode=3), counter=0)
    assert info.value.fault == FrameFault.OUT_OF_RANGE
    with pytest.raises(FrameError, match='counter'):
        codec.encode('HOST_CMD', SAMPLES['HOST_CMD'], counter=16)
    with pytest.raises(KeyError, match='NO_SUCH'):
        codec.encode('NO_SUCH', {}, counter=0)


# ---- decode refusals -----------------------------------------------------------------------------

def _raw_cmd(codec: BenchCodec, stroke_raw: int, mode: int = 1) -> bytes:
    """A HOST_CMD with arbitrary raw fields and a *valid* CRC."""
    data = bytearray(8)
    data[0:2] = stroke_raw.to_bytes(2, 'little', signed=True)
    data[4] = mode
    data[5] = 180
    data[6] = 3
    data[7] = frame_crc(0x100, data)
    return bytes(data)


def test_decode_refusals(codec: BenchCodec) -> None:
    good = codec.encode('HOST_CMD', SAMPLES['HOST_CMD'], counter=1)
    cases = [
        (dict(frame_id=0x123, data=good), FrameFault.UNKNOWN_ID),
        (dict(frame_id=0x100, data=good, is_extended_id=True), FrameFault.EXTENDED_ID),
        (dict(frame_id=0x100, data=good, is_remote_frame=True), FrameFault.REMOTE_FRAME),
        (dict(frame_id=0x100, data=good, is_fd=True), FrameFault.FD_FRAME),
        (dict(frame_id=0x100, data=good[:7]), FrameFault.WRONG_LENGTH),
        (dict(frame_id=0x100, data=good + b'\0'), FrameFault.WRONG_LENGTH),
        (dict(frame_id=0x180, data=good), FrameFault.BAD_CRC),  # right layout, wrong identifier
        (dict(frame_id=0x100, data=_raw_cmd(codec, 32001)), FrameFault.OUT_OF_RANGE),
        (dict(frame_id=0x100, data=_raw_cmd(codec, 0, mode=3)), FrameFault.OUT_OF_RANGE),
    ]
    for kwargs, fault in cases:
        frame_id = kwargs.pop('frame_id')
        data = kwargs.pop('data')
        with pytest.raises(FrameError) as info:
            codec.decode(frame_id, data, **kwargs)
        assert info.value.fault == fault, (frame_id, kwargs)
    assert codec.decode(0x100, _raw_cmd(codec, 32000)).signals['CmdStroke'] == 0.08


# ---- alive counters ----------------------------------------------------------------------------

def test_sequence_checker_rules() -> None:
    seq = SequenceChecker(max_delta=3)
    assert [seq.check(c) for c in (14, 15, 0, 1)] == [0, 0, 0, 0]  # first frame, then wrap
    assert seq.check(3) == 1  # one lost
    assert seq.check(6) == 2  # two lost
    with pytest.raises(FrameError) as info:
        seq.check(6)
    assert info.value.fault == FrameFault.COUNTER_REPEAT
    with pytest.raises(FrameError) as info:
        seq.check(11)  # increment 5 > 3
    assert info.value.fault == FrameFault.COUNTER_JUMP
    assert seq.check(12) == 0  # re-synchronised on the jump
    seq.reset()
    assert seq.check(7) == 0
    with pytest.raises(ValueError):
        SequenceChecker(0)


def test_tx_counters_wrap_peek_commit() -> None:
    tx = TxCounters(['A'])
    assert [tx.next('A') for _ in range(17)] == [*range(16), 0]
    assert tx.peek('A') == 1 and tx.peek('A') == 1
    tx.commit('A', 1)
    assert tx.peek('A') == 2
    with pytest.raises(ValueError):
        tx.commit('A', 5)


# ---- receive monitor -----------------------------------------------------------------------------

def test_rx_monitor_accepts_good_and_counts_every_defect(codec: BenchCodec) -> None:
    mon = RxMonitor(codec, ['BENCH_FB1', 'BENCH_ESTOP'], max_counter_delta=3)
    fb1 = SAMPLES['BENCH_FB1']
    frames = [codec.encode('BENCH_FB1', fb1, counter=c) for c in range(16)]
    assert mon.accept(msg(0x180, frames[0])).signals['MeasForce'] == pytest.approx(-12345.625)
    assert mon.accept(msg(0x180, frames[1])) is not None
    assert mon.accept(msg(0x180, frames[3])).lost == 1
    assert mon.accept(msg(0x180, frames[3])) is None  # repeat
    assert mon.accept(msg(0x180, frames[12])) is None  # jump
    assert mon.accept(msg(0x180, frames[13])) is not None  # resynchronised
    bad = bytearray(frames[14])
    bad[2] ^= 0x10
    assert mon.accept(msg(0x180, bytes(bad))) is None
    assert mon.accept(msg(0x180, frames[15])).lost == 1  # the bad-CRC frame counts as lost
    assert mon.accept(msg(0x180, frames[0][:6])) is None
    assert mon.accept(msg(0x180, frames[0], dlc=6)) is None
    assert mon.accept(msg(0x100, codec.encode('HOST_CMD', SAMPLES['HOST_CMD'], 0))) is None
    assert mon.accept(msg(0x7FF, bytes(8))) is None
    assert mon.accept(msg(CAN_ERR_BUSOFF, bytes(8), is_error_frame=True)) is None
    assert mon.bus_off
    assert mon.accept(msg(CAN_ERR_RESTARTED, bytes(8), is_error_frame=True)) is None
    assert not mon.bus_off
    c = mon.counts
    assert c['accepted'] == 5 and c['lost_frames'] == 2
    assert (c['counter_repeat'], c['counter_jump'], c['bad_crc']) == (1, 1, 1)
    assert (c['wrong_length'], c['unexpected_id'], c['unknown_id']) == (2, 1, 1)
    assert (c['error_frames'], c['bus_off'], c['restarted']) == (2, 1, 1)
    assert c['frames'] == 14
    assert mon.per_message_lost == {'BENCH_FB1': 2}


def test_any_frame_on_an_estop_id_requests_estop(codec: BenchCodec) -> None:
    """Fail-safe: a corrupted e-stop frame still stops (and is counted as corrupted)."""
    mon = RxMonitor(codec, ['BENCH_ESTOP'])
    assert not mon.take_estop_request()
    good = codec.encode('BENCH_ESTOP', {'BenchEstopReason': 1}, counter=0)
    assert mon.accept(msg(0x011, good)) is not None
    assert mon.take_estop_request() and not mon.take_estop_request()
    assert mon.accept(msg(0x011, good)) is not None  # e-stop frames may repeat
    assert mon.take_estop_request()
    assert mon.accept(msg(0x011, bytes(8))) is None  # bad CRC
    assert mon.take_estop_request()
    assert mon.accept(msg(0x011, b'\x01')) is None  # short
    assert mon.take_estop_request()
    assert mon.counts['bad_crc'] == 1 and mon.counts['wrong_length'] == 1


def test_rx_monitor_refuses_unknown_message_names(codec: BenchCodec) -> None:
    with pytest.raises(ValueError, match='NOPE'):
        RxMonitor(codec, ['NOPE'])


# ---- DBC conventions are enforced -------------------------------------------------------------

@pytest.mark.parametrize('edit, match', [
    (('VERSION "1"', 'VERSION "2"'), 'protocol version'),
    (('SG_ CmdCrc : 56|8@1+', 'SG_ CmdCrc : 40|8@1+'), 'overlapping'),  # strict=True load
    (('SG_ CmdForceLimit : 40|8@1+', 'SG_ CmdForceLimit : 30|8@1+'), 'overlapping'),
    (('BO_ 256 HOST_CMD: 8 HOST', 'BO_ 256 HOST_CMD: 6 HOST'), 'does not fit'),
    (('SG_ Fb1Crc : 56|8@1+', 'SG_ Fb1Check : 56|8@1+'), 'Crc'),
    (('SG_ CmdAliveCounter : 48|4@1+', 'SG_ CmdAliveCounter : 48|4@0+'), 'CmdAliveCounter'),
    (('1793 ', '2147485441 '),  # every reference to 0x701 made an extended identifier
     '11-bit'),
])
def test_dbc_violating_the_conventions_is_refused(tmp_path: Path, edit: tuple[str, str],
                                                  match: str) -> None:
    text = DBC.read_text()
    assert edit[0] in text
    bad = tmp_path / 'bad.dbc'
    bad.write_text(text.replace(edit[0], edit[1]))
    with pytest.raises(BenchInitializationError, match=match):
        BenchCodec.load(bad)


def test_missing_dbc_is_an_initialization_error(tmp_path: Path) -> None:
    with pytest.raises(BenchInitializationError, match='cannot load'):
        BenchCodec.load(tmp_path / 'nope.dbc')


def test_short_dbc_message_is_refused(tmp_path: Path) -> None:
    text = DBC.read_text().replace('BO_ 16 HOST_ESTOP: 8 HOST', 'BO_ 16 HOST_ESTOP: 7 HOST')
    text = text.replace(' SG_ HostEstopAliveCounter : 48|4@1+ (1,0) [0|15] "" BENCH\n'
                        ' SG_ HostEstopCrc : 56|8@1+ (1,0) [0|255] "" BENCH\n', '')
    bad = tmp_path / 'short.dbc'
    bad.write_text(text)
    with pytest.raises(BenchInitializationError):
        BenchCodec.load(bad)


# ---- golden frames (the same table is in docs/bench.md for bench integrators) ------------------

GOLDEN = [
    ('HOST_CMD', {'CmdStroke': 0.0125, 'CmdVelocity': -0.25, 'CmdMode': 1,
                  'CmdForceLimit': 18000}, 5, '88 13 78 EC 01 B4 05 86'),
    ('HOST_CMD', {'CmdStroke': 0.0, 'CmdVelocity': 0.0, 'CmdMode': 0, 'CmdForceLimit': 18000},
     0, '00 00 00 00 00 B4 00 33'),
    ('BENCH_FB1', {'MeasForce': 1234.375, 'MeasStroke': 0.0125, 'MeasVelocity': -0.25,
                   'BenchState': 2, 'FaultActive': 0}, 9, 'B7 07 88 13 78 EC 29 40'),
    ('BENCH_FB2', dict(SAMPLES['BENCH_FB2'], OilTemperature=42.5, FltEndStop=0,
                       FltHostRequest=0, CmdRejectCount=3, CmdLostCount=1, CmdAliveEcho=7),
     2, '9A 10 01 00 03 01 72 58'),
    ('HOST_HEARTBEAT', {'HostProtocolVersion': 1, 'HostState': 3, 'HostUptime': 12.345}, 1,
     '01 03 39 30 00 00 01 82'),
    ('BENCH_HEARTBEAT', {'BenchProtocolVersion': 1, 'BenchHbState': 1, 'BenchUptime': 12.345},
     1, '01 01 39 30 00 00 01 51'),
    ('HOST_ESTOP', {'HostEstopReason': 1}, 0, '01 00 00 00 00 00 00 B7'),
    ('BENCH_ESTOP', {'BenchEstopReason': 3}, 0, '03 00 00 00 00 00 00 52'),
]


@pytest.mark.parametrize('name, signals, counter, hexdata', GOLDEN,
                         ids=[f'{g[0]}-{g[2]}' for g in GOLDEN])
def test_golden_frames(codec: BenchCodec, name: str, signals: dict, counter: int,
                       hexdata: str) -> None:
    data = bytes.fromhex(hexdata)
    assert codec.encode(name, signals, counter) == data
    frame = codec.decode(codec.frame_id(name), data)
    assert frame.counter == counter
    assert frame.signals == pytest.approx(signals)
