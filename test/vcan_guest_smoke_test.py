"""Smoke test of real SocketCAN: python-can on vcan0, plus cantools encode/decode.

Skipped unless ``PANTO_CAN_INTERFACE=socketcan`` (so the normal host run, which collects
``*_test.py`` too, reports it as skipped).  Run it with::

    tools/vcan_qemu/run.sh test/vcan_guest_smoke_test.py

which boots a qemu guest with vcan0 when the host kernel has no CAN (see docs/vcan_qemu.md).
"""
from __future__ import annotations

import os
import random

import pytest

INTERFACE = os.environ.get('PANTO_CAN_INTERFACE', '')
CHANNEL = os.environ.get('PANTO_CAN_CHANNEL', 'vcan0')
FRAMES = 1000
TIMEOUT_S = 5.0

pytestmark = [
    pytest.mark.can_bus,
    pytest.mark.skipif(INTERFACE != 'socketcan',
                       reason='needs PANTO_CAN_INTERFACE=socketcan (run via tools/vcan_qemu/run.sh)'),
]

DBC = '''VERSION ""

NS_ :

BS_:

BU_: BENCH DAMPER

BO_ 291 DamperCommand: 8 BENCH
 SG_ Force : 0|16@1- (0.5,0) [-16384|16383.5] "N" DAMPER
 SG_ Mode : 16|4@1+ (1,0) [0|15] "" DAMPER
 SG_ Enable : 20|1@1+ (1,0) [0|1] "" DAMPER
 SG_ Counter : 24|8@1+ (1,0) [0|255] "" DAMPER

BO_ 2147484296 DamperStatusExt: 8 DAMPER
 SG_ Temperature : 0|12@1+ (0.1,-40) [-40|369.5] "degC" BENCH
 SG_ Stroke : 16|16@1- (0.01,0) [-327.68|327.67] "mm" BENCH

'''


def _frames(seed: int, n: int):
    """n random frames (standard and extended ids, DLC 0..8), reproducible from seed."""
    import can

    rng = random.Random(seed)
    out = []
    for i in range(n):
        extended = i % 3 == 0
        arbitration_id = rng.randrange(1 << 29) if extended else rng.randrange(1 << 11)
        dlc = rng.randrange(9)
        data = bytes(rng.randrange(256) for _ in range(dlc))
        out.append(can.Message(arbitration_id=arbitration_id, is_extended_id=extended,
                               dlc=dlc, data=data))
    return out


def _check_same(sent, got, where):
    assert got is not None, f'{where}: frame lost: {sent}'
    assert got.arbitration_id == sent.arbitration_id, f'{where}: id {got} != {sent}'
    assert got.is_extended_id == sent.is_extended_id, f'{where}: id kind {got} != {sent}'
    assert not got.is_remote_frame and not got.is_error_frame, f'{where}: flags {got}'
    assert got.dlc == sent.dlc, f'{where}: dlc {got} != {sent}'
    assert bytes(got.data) == bytes(sent.data), f'{where}: data {got} != {sent}'


@pytest.fixture
def bus_pair():
    import can  # no importorskip: with socketcan requested, a missing python-can is a failure

    a = can.Bus(interface=INTERFACE, channel=CHANNEL, receive_own_messages=False)
    b = can.Bus(interface=INTERFACE, channel=CHANNEL, receive_own_messages=False)
    try:
        yield a, b
    finally:
        a.shutdown()
        b.shutdown()


@pytest.mark.skipif(os.environ.get('PANTO_IN_VCAN_GUEST') != '1', reason='qemu guest only')
def test_guest_has_no_network_device():
    """The qemu guest runs with -nodefaults -nic none: only lo and vcan0 exist."""
    assert sorted(os.listdir('/sys/class/net')) == ['lo', CHANNEL]
    with open(f'/sys/class/net/{CHANNEL}/type') as f:
        assert f.read().strip() == '280'  # ARPHRD_CAN


def test_vcan_exchange_1000_frames_each_way(bus_pair):
    a, b = bus_pair
    for direction, (tx, rx), seed in (('a->b', (a, b), 1), ('b->a', (b, a), 2)):
        # ping-pong one frame at a time so the socket queues can never overflow
        for sent in _frames(seed, FRAMES):
            tx.send(sent, timeout=TIMEOUT_S)
            got = rx.recv(timeout=TIMEOUT_S)
            _check_same(sent, got, direction)
        assert tx.recv(timeout=0.0) is None, f'{direction}: sender saw its own frame'


def test_vcan_burst_and_filter(bus_pair):
    """A burst of 200 frames arrives complete and in order; a hardware filter drops the rest."""
    a, b = bus_pair
    sent = _frames(3, 200)
    for msg in sent:
        a.send(msg, timeout=TIMEOUT_S)
    for msg in sent:
        _check_same(msg, b.recv(timeout=TIMEOUT_S), 'burst')
    b.set_filters([{'can_id': 0x123, 'can_mask': 0x7FF, 'extended': False}])
    import can
    a.send(can.Message(arbitration_id=0x124, is_extended_id=False, data=b'\x01'))
    a.send(can.Message(arbitration_id=0x123, is_extended_id=False, data=b'\x02'))
    got = b.recv(timeout=TIMEOUT_S)
    assert got is not None and got.arbitration_id == 0x123 and bytes(got.data) == b'\x02'
    assert b.recv(timeout=0.1) is None


def test_cantools_roundtrip_over_vcan(bus_pair):
    import can
    import cantools

    db = cantools.database.load_string(DBC, database_format='dbc')
    cmd = db.get_message_by_name('DamperCommand')
    ext = db.get_message_by_name('DamperStatusExt')
    assert cmd.frame_id == 0x123 and not cmd.is_extended_frame
    assert ext.frame_id == 0x288 and ext.is_extended_frame

    a, b = bus_pair
    values = {'Force': -1234.5, 'Mode': 3, 'Enable': 1, 'Counter': 200}
    payload = cmd.encode(values)
    assert len(payload) == 8
    a.send(can.Message(arbitration_id=cmd.frame_id, is_extended_id=False, data=payload))
    got = b.recv(timeout=TIMEOUT_S)
    assert got is not None
    decoded = db.decode_message(got.arbitration_id, got.data)
    assert decoded['Force'] == pytest.approx(-1234.5)
    assert (decoded['Mode'], decoded['Enable'], decoded['Counter']) == (3, 1, 200)

    payload = ext.encode({'Temperature': 85.3, 'Stroke': -12.34})
    b.send(can.Message(arbitration_id=ext.frame_id, is_extended_id=True, data=payload))
    got = a.recv(timeout=TIMEOUT_S)
    assert got is not None and got.is_extended_id
    decoded = ext.decode(got.data)
    assert decoded['Temperature'] == pytest.approx(85.3, abs=0.05)
    assert decoded['Stroke'] == pytest.approx(-12.34, abs=0.005)
