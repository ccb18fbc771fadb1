"""Reading recordings: CSV and rosbag2 round trips, and every refusal names the problem."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from panto_ros.analysis.recording import (damper_recording, read_damper_recording,
                                          read_pantograph_runs, write_damper_csv)
from panto_ros.errors import DataError, RecordingError


def _record(T=4.0, rate=1000.0, temperature=True, xdot=True):
    t = np.arange(int(T * rate)) / rate
    w = 2 * math.pi * 2.0
    x = 0.01 * np.sin(w * t)
    v = 0.01 * w * np.cos(w * t)
    F = 9500.0 * v
    cols = {'t': t, 'x': x, 'force': F}
    if xdot:
        cols['xdot'] = v
    if temperature:
        cols['temperature'] = np.linspace(-5.0, 30.0, t.size)
    return cols


def _csv(path, cols, header=None):
    names = list(cols)
    np.savetxt(path, np.column_stack([cols[n] for n in names]), delimiter=',',
               header=header if header is not None else ','.join(names), comments='', fmt='%.10g')
    return str(path)


def test_csv_round_trip(tmp_path):
    c = _record()
    path = write_damper_csv(tmp_path / 'r.csv', c['t'], c['x'], c['force'], c['xdot'],
                            c['temperature'], comment='bench run 1')
    rec = read_damper_recording(path)
    assert rec.fmt == 'csv' and rec.n == c['t'].size
    np.testing.assert_allclose(rec.x, c['x'], atol=1e-9)
    np.testing.assert_allclose(rec.force, c['force'], rtol=1e-5)
    np.testing.assert_allclose(rec.xdot, c['xdot'], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(rec.temperature, c['temperature'], atol=1e-3)
    assert rec.rate == pytest.approx(1000.0)


def test_csv_with_units_in_the_header_and_extra_columns(tmp_path):
    c = _record(temperature=False, xdot=False)
    c['strain'] = np.zeros_like(c['t'])
    path = _csv(tmp_path / 'u.csv', c, header='t [s],x [m],force (N),strain')
    rec = read_damper_recording(path)
    assert rec.xdot is None and rec.temperature is None
    assert any('strain' in n for n in rec.notes)


@pytest.mark.parametrize('drop', ['t', 'x', 'force'])
def test_missing_column_is_named(tmp_path, drop):
    c = _record()
    del c[drop]
    with pytest.raises(DataError, match=f"missing column '{drop}'"):
        read_damper_recording(_csv(tmp_path / 'm.csv', c))


@pytest.mark.parametrize('col', ['x', 'force', 'temperature'])
def test_nan_is_named_with_its_row(tmp_path, col):
    c = _record()
    c[col][1234] = np.nan
    with pytest.raises(DataError, match=f"column '{col}' has 1 NaN.*data row 1235"):
        read_damper_recording(_csv(tmp_path / 'n.csv', c))


def test_empty_cell_counts_as_missing(tmp_path):
    c = _record(temperature=False, xdot=False)
    path = _csv(tmp_path / 'e.csv', c)
    lines = open(path).read().splitlines()
    parts = lines[10].split(',')
    parts[2] = ''
    lines[10] = ','.join(parts)
    open(path, 'w').write('\n'.join(lines) + '\n')
    with pytest.raises(DataError, match="column 'force'.*NaN/missing"):
        read_damper_recording(path)


def test_non_monotonic_time(tmp_path):
    c = _record()
    c['t'][2000], c['t'][2001] = c['t'][2001], c['t'][2000]
    with pytest.raises(DataError, match='not strictly increasing'):
        read_damper_recording(_csv(tmp_path / 't.csv', c))


def test_too_short(tmp_path):
    c = _record(T=1.0)
    with pytest.raises(DataError, match='too short'):
        read_damper_recording(_csv(tmp_path / 's.csv', c))


@pytest.mark.parametrize('change, match', [
    (lambda c: c.update(x=c['x'] * 1e3), 'looks like mm'),
    (lambda c: c.update(x=c['x'] + 0.46), 'damper length s'),
    (lambda c: c.update(force=c['force'] / 1e3), 'looks like kN'),
    (lambda c: c.update(xdot=c['xdot'] * 1e3), 'mm/s'),
    (lambda c: c.update(xdot=-c['xdot']), 'opposite sign'),
    (lambda c: c.update(temperature=c['temperature'] + 273.15), 'looks like K'),
    (lambda c: c.update(t=c['t'] * 1e3), 't in ms'),
])
def test_units_clearly_wrong(tmp_path, change, match):
    c = _record()
    change(c)
    with pytest.raises(DataError, match=match):
        read_damper_recording(_csv(tmp_path / 'w.csv', c))


def test_unit_in_the_header_that_contradicts_si(tmp_path):
    c = _record(temperature=False, xdot=False)
    with pytest.raises(DataError, match=r"column 'x' is in 'mm'.*convert mm to m"):
        read_damper_recording(_csv(tmp_path / 'h.csv', c, header='t,x [mm],force'))


def test_no_header_and_not_a_number(tmp_path):
    c = _record(temperature=False, xdot=False)
    with pytest.raises(DataError, match='no header row'):
        read_damper_recording(_csv(tmp_path / 'nh.csv', c, header='0,0,0'))
    path = _csv(tmp_path / 'nn.csv', c)
    lines = open(path).read().splitlines()
    lines[5] = lines[5].replace(lines[5].split(',')[1], 'abc', 1)
    open(path, 'w').write('\n'.join(lines) + '\n')
    with pytest.raises(DataError, match="'abc' is not a number"):
        read_damper_recording(path)
    with pytest.raises(DataError, match='no such file'):
        read_damper_recording(tmp_path / 'absent.csv')


def test_damper_recording_from_arrays_validates_too():
    c = _record()
    with pytest.raises(DataError, match="column 'force' has shape"):
        damper_recording(c['t'], c['x'], c['force'][:-1])
    with pytest.raises(DataError, match='does not move'):
        damper_recording(c['t'], np.zeros_like(c['t']), c['force'])


# -- rosbag2 ----------------------------------------------------------------------------------
def _write_bag(path, c, storage='MCAP', stamps_equal=True):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    JS = ts.types['sensor_msgs/msg/JointState']
    WS = ts.types['geometry_msgs/msg/WrenchStamped']
    W = ts.types['geometry_msgs/msg/Wrench']
    V3 = ts.types['geometry_msgs/msg/Vector3']
    TM = ts.types['sensor_msgs/msg/Temperature']
    H = ts.types['std_msgs/msg/Header']
    Time = ts.types['builtin_interfaces/msg/Time']

    def hdr(t):
        ns = int(round(t * 1e9))
        return H(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id='')

    t0 = 100.0   # stamps need not start at 0
    with Writer(path, version=Writer.VERSION_LATEST,
                storage_plugin=getattr(StoragePlugin, storage)) as w:
        ck = w.add_connection('/panto/damper/kinematics', JS.__msgtype__, typestore=ts)
        cf = w.add_connection('/panto/damper/force', WS.__msgtype__, typestore=ts)
        ct = w.add_connection('/panto/bench/temperature', TM.__msgtype__, typestore=ts)
        for i, t in enumerate(c['t']):
            ns = int(round((t0 + t) * 1e9))
            m = JS(header=hdr(t0 + t), name=['s', 'x'],
                   position=np.array([0.46 + c['x'][i], c['x'][i]]),
                   velocity=np.array([c['xdot'][i], c['xdot'][i]]), effort=np.array([], dtype=float))
            w.write(ck, ns, ts.serialize_cdr(m, JS.__msgtype__))
            tf = t0 + t + (0.0 if stamps_equal else 0.0004)
            f = WS(header=hdr(tf), wrench=W(force=V3(x=0.0, y=0.0, z=float(c['force'][i])),
                                             torque=V3(x=0.0, y=0.0, z=0.0)))
            w.write(cf, ns, ts.serialize_cdr(f, WS.__msgtype__))
            if i % 100 == 0:
                tm = TM(header=hdr(t0 + t), temperature=float(c['temperature'][i]), variance=0.0)
                w.write(ct, ns, ts.serialize_cdr(tm, TM.__msgtype__))
    return str(path)


@pytest.mark.parametrize('storage', ['MCAP', 'SQLITE3'])
def test_bag_round_trip(tmp_path, storage):
    c = _record(T=3.5)
    path = _write_bag(tmp_path / 'bag', c, storage)
    rec = read_damper_recording(path)
    assert rec.fmt == 'rosbag2' and rec.n == c['t'].size
    np.testing.assert_allclose(rec.t, c['t'], atol=1e-8)
    np.testing.assert_allclose(rec.x, c['x'], atol=1e-12)
    np.testing.assert_allclose(rec.xdot, c['xdot'], atol=1e-12)
    np.testing.assert_allclose(rec.force, c['force'], atol=1e-9)
    # temperature at 10 Hz, interpolated onto the 1 kHz kinematics
    np.testing.assert_allclose(rec.temperature[::100], c['temperature'][::100], atol=1e-9)


def test_bag_with_offset_force_stamps_is_interpolated(tmp_path):
    c = _record(T=3.5)
    rec = read_damper_recording(_write_bag(tmp_path / 'bag', c, stamps_equal=False))
    assert any('interpolated' in n for n in rec.notes)
    # F(t) sampled 0.4 ms late: interpolation gives F(t - 0.4 ms) back
    w = 2 * math.pi * 2.0
    ref = 9500.0 * 0.01 * w * np.cos(w * (c['t'] - 0.0004))
    np.testing.assert_allclose(rec.force[1:], ref[1:], atol=0.05)


def test_truncated_mcap_bag_names_the_file_and_what_was_read(tmp_path):
    c = _record(T=12.0, temperature=True)
    path = _write_bag(tmp_path / 'bag', c, 'MCAP')
    mcap = [os.path.join(path, f) for f in os.listdir(path) if f.endswith('.mcap')][0]
    size = os.path.getsize(mcap)
    with open(mcap, 'r+b') as fh:
        fh.truncate(int(size * 0.6))
    pattern = r"bag '.*bag\.mcap' is truncated.*could read \d+ message"
    with pytest.raises(RecordingError, match=pattern) as err:
        read_damper_recording(path)
    partial = err.value.partial
    n_read = len(partial['/panto/damper/kinematics'])
    assert 0 < n_read < c['t'].size
    rec = read_damper_recording(path, allow_partial=True)
    assert rec.n == n_read and rec.duration < 12.0
    assert any('truncated' in n for n in rec.notes)
    np.testing.assert_allclose(rec.x, c['x'][:rec.n], atol=1e-12)


def test_truncated_sqlite_bag_is_refused(tmp_path):
    c = _record(T=3.5)
    path = _write_bag(tmp_path / 'bag', c, 'SQLITE3')
    db = [os.path.join(path, f) for f in os.listdir(path) if f.endswith('.db3')][0]
    with open(db, 'r+b') as fh:
        fh.truncate(os.path.getsize(db) // 3)
    with pytest.raises(RecordingError, match=r"bag '.*\.db3' is truncated or corrupt"):
        read_damper_recording(path)


def test_bag_without_the_force_topic(tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / 'b', version=Writer.VERSION_LATEST) as w:
        conn = w.add_connection('/panto/other', 'std_msgs/msg/Float64', typestore=ts)
        w.write(conn, 1, ts.serialize_cdr(ts.types['std_msgs/msg/Float64'](data=1.0),
                                          'std_msgs/msg/Float64'))
    with pytest.raises(DataError, match='missing topic /panto/damper/kinematics'):
        read_damper_recording(tmp_path / 'b')


# -- pantograph runs --------------------------------------------------------------------------
def test_pantograph_runs_index(tmp_path):
    import yaml
    t = np.arange(2000) / 1000.0
    for name, v in (('a.csv', 200.0), ('b.csv', 0.0)):
        _csv(tmp_path / name, {'t': t, 'speed_kmh': np.full_like(t, v),
                               'contact_force': 70.0 + np.sin(t), 'collector_height': 1.6 + 0 * t})
    yaml.safe_dump({'kind': 'panto_ros/pantograph_runs',
                    'runs': [{'file': 'a.csv', 'scenario': 'operating'},
                             {'file': 'b.csv', 'scenario': 'raising', 'speed_kmh': 0.0}]},
                   open(tmp_path / 'runs.yaml', 'w'))
    runs = read_pantograph_runs(tmp_path)
    assert [r['scenario'] for r in runs] == ['operating', 'raising']
    assert runs[0]['speed_kmh'] == 200.0
    np.testing.assert_allclose(runs[0]['contact_force'], 70.0 + np.sin(t), atol=1e-9)
    single = read_pantograph_runs(tmp_path / 'a.csv', scenario='operating')
    assert single[0]['speed_kmh'] == 200.0
    with pytest.raises(DataError, match='needs its scenario'):
        read_pantograph_runs(tmp_path / 'a.csv')
    _csv(tmp_path / 'c.csv', {'t': t, 'speed_kmh': 0 * t})
    with pytest.raises(DataError, match='neither contact_force nor collector_height'):
        read_pantograph_runs(tmp_path / 'c.csv', scenario='raising')
