"""Reading measured recordings: the one module of ``analysis/`` that sees a file format.

Two formats, two levels:

* **CSV** with a header row, SI units (optionally written ``name [unit]``).  Damper level:
  ``t`` [s], ``x`` [m] (stroke from mid-stroke, Eqs. 41-43, extension positive), ``force`` [N]
  (tension positive), optional ``xdot`` [m/s] and ``temperature`` [degC].  Pantograph level:
  ``t`` [s], ``speed_kmh`` [km/h], ``contact_force`` [N], ``collector_height`` [m] as
  available, several runs listed in a ``runs.yaml`` index (``kind: panto_ros/pantograph_runs``,
  ``runs: [{file, scenario, speed_kmh}]``, the format of
  :mod:`panto_ros.analysis.synth_pantograph`).  Lines starting with ``#`` are comments.
* **rosbag2** (a bag folder with ``metadata.yaml``, sqlite3 or mcap storage), read with
  ``rosbags`` and the ``ROS2_JAZZY`` typestore, topics of :mod:`panto_ros.middleware.topics`:
  ``/panto/damper/kinematics`` (JointState, names ['s', 'x'], position [m], velocity [m/s]),
  ``/panto/damper/force`` (WrenchStamped, ``wrench.force.z`` [N]), ``/panto/bench/temperature``
  (Temperature [degC]), ``/panto/contact/force`` (WrenchStamped) and ``/panto/head/state``
  (JointState ['y_h']).  Time is ``header.stamp``; the force and temperature are aligned to the
  kinematics samples (exactly when the stamps agree, else by linear interpolation).  Pantograph
  runs keep their true sim-time stamps (t = 0 is the scenario's command), so a bag that starts
  late stays aligned with the simulation; a bag whose stamps are wall-clock times (> 10^6 s)
  is counted from its first sample, with a note.  What a bag lacks -- a topic without messages,
  a late start, gaps inside a topic, the two topics covering different spans (only the common
  span is used, never extrapolated), steps the recorder reported lost -- goes into the run's
  ``notes`` and is logged as a warning (``panto diagnose`` prints it).

Validation (:func:`validate_damper`) refuses, with a :class:`~panto_ros.errors.DataError` that
names the column and the problem: a missing column, NaN/inf values, non-increasing time, a
record too short (< :data:`MIN_DURATION` s or < :data:`MIN_SAMPLES` samples) or too coarsely
sampled (< :data:`MIN_RATE` Hz: t in ms?), sampling gaps, and units that are clearly wrong: a
stroke beyond 0.5 m (mm?), a stroke that looks like the damper length s, a force below 1 N
while the damper moves (kN?), an xdot beyond 10 m/s or 1000 times dx/dt (mm/s?) or of the wrong
sign, a temperature above 150 (K?).  A bag that cannot be read to its end (truncated, corrupt)
raises :class:`~panto_ros.errors.RecordingError` naming the file and reporting what could be
read; ``allow_partial=True`` returns that part instead (with a note).

Usage
-----
1. ``rec = read_damper_recording('bench.csv')`` (or a bag folder); ``rec.t``, ``rec.x``, ...
2. ``runs = read_pantograph_runs('runs/')`` -> list of dicts for ``diagnose_pantograph``.
3. ``damper_recording(t, x, force, ...)`` validates arrays from elsewhere (e.g. ``panto synth``).
"""
from __future__ import annotations

import csv
import logging
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from panto_ros.errors import DataError, RecordingError

_log = logging.getLogger(__name__)
SIM_TIME_LIMIT = 1e6
"""Stamps below this [s] are sim time (from the scenario's start); above, wall-clock time."""

__all__ = ['DamperRecording', 'read_damper_recording', 'damper_recording', 'validate_damper',
           'read_csv_columns', 'write_damper_csv', 'read_bag_messages', 'read_pantograph_runs',
           'is_bag', 'MIN_DURATION', 'MIN_SAMPLES', 'MIN_RATE', 'DAMPER_COLUMNS']

DAMPER_COLUMNS = {'t': 's', 'x': 'm', 'force': 'N', 'xdot': 'm/s', 'temperature': 'degC'}
"""Damper-level CSV columns and their units (the first three are required)."""
REQUIRED_DAMPER = ('t', 'x', 'force')
PANTOGRAPH_COLUMNS = {'t': 's', 'speed_kmh': 'km/h', 'contact_force': 'N', 'collector_height': 'm'}
"""Pantograph-level CSV columns and their units."""
RUNS_FILE_KIND = 'panto_ros/pantograph_runs'

MIN_DURATION = 3.0
"""Shortest damper record [s]: three 1 s train/held-out blocks."""
MIN_SAMPLES = 500
"""Fewest damper samples."""
MIN_RATE = 100.0
"""Lowest damper sample rate [Hz] (bench excitation reaches 10 Hz)."""
MAX_GAP_FACTOR = 5.0
"""A sample interval longer than this times the median is a gap."""
MAX_STROKE = 0.5
"""|x| above this [m] is not a pantograph damper stroke (mm?)."""
MIN_DAMPING = 50.0
"""RMS force / RMS stroke rate below this [N s/m] means the force is not in N (kN?): the
dampers of the paper have C0 = 4000-15570 N s/m (Sect. 3.1), a force in kN gives 4-16."""

_NON_SI = {'mm': 'm', 'cm': 'm', 'kn': 'N', 'mm/s': 'm/s', 'ms': 's', 'k': 'degC', 'kelvin': 'degC',
           'km/h': 'm/s', 'degf': 'degC'}


@dataclass
class DamperRecording:
    """A validated damper record (SI units).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time [s], strictly increasing.
    x : ndarray, shape (n,)
        Stroke from mid-stroke [m], extension positive.
    force : ndarray, shape (n,)
        Damper force [N], tension positive.
    xdot : ndarray or None
        Stroke rate [m/s] if measured.
    temperature : ndarray or None
        Oil temperature [degC] if measured.
    source : str
        File or bag the data came from.
    fmt : str
        'csv', 'rosbag2' or 'arrays'.
    notes : list of str
        What the reader noticed (partial bag, interpolated topics, ignored columns).
    """

    t: np.ndarray
    x: np.ndarray
    force: np.ndarray
    xdot: np.ndarray | None = None
    temperature: np.ndarray | None = None
    source: str = '<arrays>'
    fmt: str = 'arrays'
    notes: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """Covered time [s]."""
        return float(self.t[-1] - self.t[0])

    @property
    def rate(self) -> float:
        """Sample rate [Hz] from the median interval."""
        return float(1.0 / np.median(np.diff(self.t)))

    def summary(self) -> dict[str, Any]:
        """JSON-friendly description."""
        return {'source': self.source, 'format': self.fmt, 'samples': self.n,
                'duration_s': self.duration, 'rate_hz': self.rate,
                'x_range_m': [float(self.x.min()), float(self.x.max())],
                'force_range_N': [float(self.force.min()), float(self.force.max())],
                'xdot': 'measured' if self.xdot is not None else 'derived',
                'temperature_range_degC': (None if self.temperature is None else
                                           [float(self.temperature.min()),
                                            float(self.temperature.max())]),
                'notes': list(self.notes)}


# ---------------------------------------------------------------------------------------------
# validation

def _finite(name: str, y: np.ndarray, t: np.ndarray | None, where: str) -> None:
    bad = ~np.isfinite(y)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        at = f' (t = {t[k]:.6g} s)' if t is not None and np.isfinite(t[k]) else ''
        raise DataError(f'{where}: column {name!r} has {int(bad.sum())} NaN/missing/inf '
                        f'value(s), first at data row {k + 1}{at}')


def check_time(t: np.ndarray, where: str, min_duration: float, min_samples: int,
               min_rate: float | None = None) -> None:
    """Refuse a time base that is not finite and strictly increasing, too short or too coarse.

    Raises
    ------
    DataError
    """
    _finite('t', t, None, where)
    if t.size < 2:
        raise DataError(f'{where}: too short: {t.size} sample(s) (need at least {min_samples})')
    dt = np.diff(t)
    if (dt <= 0.0).any():
        k = int(np.flatnonzero(dt <= 0.0)[0])
        raise DataError(f'{where}: time is not strictly increasing at data row {k + 2} '
                        f'(t = {t[k + 1]:.6g} s after {t[k]:.6g} s)')
    med = float(np.median(dt))
    if min_rate is not None and 1.0 / med < min_rate:
        raise DataError(f'{where}: sample rate {1.0 / med:.3g} Hz is too low (need at least '
                        f'{min_rate:g} Hz; is t in ms instead of s?)')
    if t.size < min_samples or t[-1] - t[0] < min_duration:
        raise DataError(f'{where}: too short: {t[-1] - t[0]:.3g} s, {t.size} samples (need at '
                        f'least {min_duration:g} s and {min_samples} samples)')
    if dt.max() > MAX_GAP_FACTOR * med:
        k = int(np.argmax(dt))
        raise DataError(f'{where}: sampling gap of {dt[k]:.3g} s at t = {t[k]:.6g} s '
                        f'({dt[k] / med:.0f} times the {med:.3g} s interval); split the record')


def _apparent_damping(t: np.ndarray, x: np.ndarray, force: np.ndarray) -> float | None:
    """RMS(F) / RMS(dx/dt) over samples moving faster than 5 mm/s [N s/m] (None: no motion)."""
    k = 11
    v = np.gradient(np.convolve(x, np.ones(k) / k, mode='same'), t)
    m = np.abs(v) > 5e-3
    m[:k] = m[-k:] = False
    if m.sum() < 50:
        return None
    return float(np.sqrt(np.mean(force[m] ** 2)) / np.sqrt(np.mean(v[m] ** 2)))


def validate_damper(t: np.ndarray, x: np.ndarray, force: np.ndarray,
                    xdot: np.ndarray | None = None, temperature: np.ndarray | None = None,
                    where: str = '<arrays>') -> list[str]:
    """Check a damper record; returns notes, raises :class:`DataError` on unusable data.

    Parameters
    ----------
    t, x, force : ndarray, shape (n,)
        Time [s], stroke [m], force [N].
    xdot, temperature : ndarray, optional
        Stroke rate [m/s], oil temperature [degC].
    where : str
        Name of the source, for the messages.
    """
    notes: list[str] = []
    cols = {'t': t, 'x': x, 'force': force, 'xdot': xdot, 'temperature': temperature}
    for name, y in cols.items():
        if y is None:
            continue
        if y.ndim != 1 or y.size != t.size:
            raise DataError(f'{where}: column {name!r} has shape {y.shape}, t has {t.shape}')
        _finite(name, y, t, where)
    check_time(t, where, MIN_DURATION, MIN_SAMPLES, MIN_RATE)
    ax = float(np.max(np.abs(x)))
    span = float(np.ptp(x))
    if ax > MAX_STROKE:
        raise DataError(f'{where}: stroke x reaches {ax:.4g}: units clearly wrong (x must be in m; '
                        f'|x| > {MAX_STROKE} m looks like mm)')
    if span < 1e-4:
        raise DataError(f'{where}: stroke x spans only {span:.3g} m: the damper does not move')
    if float(np.min(x)) > 0.2:
        raise DataError(f'{where}: stroke x stays within {float(np.min(x)):.4g}..'
                        f'{float(np.max(x)):.4g} m: looks like the damper length s; x is the '
                        'stroke from mid-stroke, x = s - s0 (Eq. 43)')
    af = float(np.max(np.abs(force)))
    if af < 1.0 and span > 1e-3:
        raise DataError(f'{where}: force never exceeds {af:.3g} while the damper moves {1e3 * span:.1f} mm: '
                        'units clearly wrong (force must be in N; this looks like kN)')
    c_app = _apparent_damping(t, x, force)
    if c_app is not None and c_app < MIN_DAMPING:
        raise DataError(f'{where}: force / stroke rate is only {c_app:.3g} N s/m (RMS over the moving '
                        f'samples; a pantograph damper has 10^3-10^5): units clearly wrong (force '
                        'must be in N, this looks like kN; or x in km)')
    if af > 1e6:
        raise DataError(f'{where}: force reaches {af:.3g}: units clearly wrong (force must be in N)')
    if xdot is not None:
        av = float(np.max(np.abs(xdot)))
        if av > 10.0:
            raise DataError(f'{where}: xdot reaches {av:.3g}: units clearly wrong (xdot must be in '
                            'm/s; > 10 m/s looks like mm/s)')
        d = np.gradient(x, t)
        den = float(np.dot(d, d))
        if den > 0.0:
            ratio = float(np.dot(xdot, d) / den)
            if ratio < 0.0:
                raise DataError(f'{where}: xdot has the opposite sign of dx/dt (ratio {ratio:.3g}); '
                                'extension must be positive in both')
            if ratio > 100.0 or ratio < 0.01:
                raise DataError(f'{where}: xdot is {ratio:.3g} times dx/dt: units clearly wrong '
                                '(xdot in m/s and x in m; mm/s?)')
            if not 0.7 < ratio < 1.4:
                notes.append(f'xdot is {ratio:.2f} times dx/dt: check the velocity sensor')
    if temperature is not None:
        hi, lo = float(np.max(temperature)), float(np.min(temperature))
        if hi > 150.0:
            raise DataError(f'{where}: temperature reaches {hi:.4g}: units clearly wrong '
                            '(degC expected; > 150 looks like K)')
        if lo < -80.0:
            raise DataError(f'{where}: temperature down to {lo:.4g} degC is not an oil temperature')
    return notes


def damper_recording(t: Any, x: Any, force: Any, xdot: Any = None, temperature: Any = None,
                     source: str = '<arrays>', fmt: str = 'arrays',
                     notes: Sequence[str] = ()) -> DamperRecording:
    """Validate arrays into a :class:`DamperRecording` (see :func:`validate_damper`)."""
    def arr(v: Any, name: str) -> np.ndarray | None:
        if v is None:
            return None
        try:
            return np.asarray(v, dtype=float)
        except (TypeError, ValueError) as err:
            raise DataError(f'{source}: column {name!r} is not numeric ({err})') from None
    ta, xa, fa = arr(t, 't'), arr(x, 'x'), arr(force, 'force')
    va, Ta = arr(xdot, 'xdot'), arr(temperature, 'temperature')
    assert ta is not None and xa is not None and fa is not None
    found = validate_damper(ta, xa, fa, va, Ta, where=source)
    return DamperRecording(ta, xa, fa, va, Ta, source, fmt, list(notes) + found)


# ---------------------------------------------------------------------------------------------
# CSV

_HEAD = re.compile(r'^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:[\[(]\s*([^\])]*)\s*[\])])?\s*$')


def read_csv_columns(path: str | os.PathLike[str],
                     units: Mapping[str, str] | None = None) -> dict[str, np.ndarray]:
    """Read a numeric CSV with a header row into columns (``#`` lines are comments).

    A header cell may carry its unit, ``x [m]`` or ``x (m)``; a unit that contradicts
    ``units`` (e.g. ``x [mm]`` where m is expected) is refused.

    Raises
    ------
    DataError
        Unreadable file, no header row, a row of the wrong length, a non-numeric cell, a
        column in the wrong unit.
    """
    path = os.fspath(path)
    try:
        with open(path, encoding='utf-8', newline='') as fh:
            lines = [ln for ln in fh if ln.strip() and not ln.lstrip().startswith('#')]
    except OSError as err:
        raise DataError(f'CSV {path!r}: {err.strerror}') from err
    except UnicodeDecodeError as err:
        raise DataError(f'CSV {path!r}: not a text file ({err.reason})') from err
    if not lines:
        raise DataError(f'CSV {path!r}: empty')
    rows = list(csv.reader(lines))
    header = [h.strip() for h in rows[0]]
    names: list[str] = []
    for cell in header:
        m = _HEAD.match(cell)
        if not m:
            try:
                float(cell)
            except ValueError:
                raise DataError(f'CSV {path!r}: header cell {cell!r} is not a column name') from None
            raise DataError(f'CSV {path!r}: no header row (the first row is numbers); '
                            f'expected column names such as {", ".join(units or DAMPER_COLUMNS)}')
        name, unit = m.group(1), (m.group(2) or '').strip()
        if unit and units and name in units and unit.lower() != units[name].lower():
            hint = _NON_SI.get(unit.lower())
            raise DataError(f'CSV {path!r}: column {name!r} is in {unit!r}; expected '
                            f'{units[name]!r}' + (f' (convert {unit} to {hint})' if hint else ''))
        names.append(name)
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise DataError(f'CSV {path!r}: duplicate column(s) {dup}')
    body = rows[1:]
    if not body:
        raise DataError(f'CSV {path!r}: header only, no data rows')
    width = len(names)
    for k, row in enumerate(body):
        if len(row) != width:
            raise DataError(f'CSV {path!r}: data row {k + 1} has {len(row)} cells, the header '
                            f'names {width} columns')
    cols: dict[str, np.ndarray] = {}
    for i, name in enumerate(names):
        cells = [row[i].strip() for row in body]
        try:
            cols[name] = np.array([float(c) if c else math.nan for c in cells], dtype=float)
        except ValueError:
            k = next(j for j, c in enumerate(cells) if c and not _is_float(c))
            raise DataError(f'CSV {path!r}: column {name!r}, data row {k + 1}: {cells[k]!r} '
                            'is not a number') from None
    return cols


def _is_float(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def read_damper_csv(path: str | os.PathLike[str]) -> DamperRecording:
    """Read and validate a damper-level CSV (columns: :data:`DAMPER_COLUMNS`)."""
    path = os.fspath(path)
    cols = read_csv_columns(path, DAMPER_COLUMNS)
    missing = [c for c in REQUIRED_DAMPER if c not in cols]
    if missing:
        raise DataError(f'CSV {path!r}: missing column {missing[0]!r} (required: '
                        f'{", ".join(REQUIRED_DAMPER)}; found: {", ".join(cols)})')
    notes = []
    extra = [c for c in cols if c not in DAMPER_COLUMNS]
    if extra:
        notes.append(f'ignored column(s): {", ".join(extra)}')
    return damper_recording(cols['t'], cols['x'], cols['force'], cols.get('xdot'),
                            cols.get('temperature'), source=path, fmt='csv', notes=notes)


def write_damper_csv(path: str | os.PathLike[str], t: np.ndarray, x: np.ndarray,
                     force: np.ndarray, xdot: np.ndarray | None = None,
                     temperature: np.ndarray | None = None, comment: str = '') -> str:
    """Write a damper-level CSV (header row ``t,x,force[,xdot][,temperature]``, SI units)."""
    path = os.fspath(path)
    names, data, fmt = ['t', 'x', 'force'], [t, x, force], ['%.6f', '%.9g', '%.6g']
    if xdot is not None:
        names.append('xdot')
        data.append(xdot)
        fmt.append('%.9g')
    if temperature is not None:
        names.append('temperature')
        data.append(temperature)
        fmt.append('%.6g')
    header = ','.join(names)
    if comment:
        header = ''.join(f'# {ln}\n' for ln in comment.splitlines()) + header
    np.savetxt(path, np.column_stack(data), delimiter=',', header=header, comments='', fmt=fmt)
    return path


# ---------------------------------------------------------------------------------------------
# rosbag2

def is_bag(path: str | os.PathLike[str]) -> bool:
    """True for a rosbag2 folder (metadata.yaml) or a .mcap/.db3 storage file."""
    path = os.fspath(path)
    if os.path.isdir(path):
        return os.path.exists(os.path.join(path, 'metadata.yaml')) or any(
            f.endswith(('.mcap', '.db3')) for f in os.listdir(path))
    return path.endswith(('.mcap', '.db3'))


def _storage_file(path: str) -> str:
    if os.path.isdir(path):
        files = sorted(f for f in os.listdir(path) if f.endswith(('.mcap', '.db3')))
        return os.path.join(path, files[0]) if files else path
    return path


def read_bag_messages(path: str | os.PathLike[str], topics: Sequence[str],
                      allow_partial: bool = False) -> tuple[dict[str, list[Any]], list[str]]:
    """Deserialised messages of some topics of a rosbag2 (ROS2_JAZZY typestore).

    Parameters
    ----------
    path : path-like
        Bag folder (or its .mcap / .db3 file).
    topics : sequence of str
    allow_partial : bool
        Return what could be read from a truncated/corrupt bag (with a note) instead of raising.

    Returns
    -------
    messages : dict of topic to list of messages (in storage order)
    notes : list of str

    Raises
    ------
    RecordingError
        The bag cannot be opened or read to its end: the message names the file and how many
        messages (and which time span) could be read.
    """
    try:
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as err:  # pragma: no cover - rosbags is a declared extra
        raise RecordingError(f'reading bags needs rosbags (pip install rosbags): {err}') from err
    path = os.fspath(path)
    bag_dir = path if os.path.isdir(path) else os.path.dirname(path) or '.'
    typestore = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list[Any]] = {tp: [] for tp in topics}
    notes: list[str] = []
    try:
        with Reader(bag_dir) as reader:
            conns = [c for c in reader.connections if c.topic in out]
            if conns:   # (an empty list would mean every connection)
                for conn, stamp, raw in reader.messages(connections=conns):
                    out[conn.topic].append(typestore.deserialize_cdr(raw, conn.msgtype))
        return out, notes
    except Exception as err:  # rosbags raises ReaderError, sqlite/mcap/struct errors
        first_error = err
    # Partial recovery: mcap chunks can be read one after the other up to the damage.
    out = {tp: [] for tp in topics}
    stamps = []
    storage = _storage_file(path)
    recovered_error = None
    if storage.endswith('.mcap') and os.path.isfile(storage):
        try:
            for topic, msgtype, stamp, raw in _mcap_stream(storage):
                if topic in out:
                    out[topic].append(typestore.deserialize_cdr(raw, msgtype))
                    stamps.append(stamp)
        except Exception as err:  # the damage itself
            recovered_error = err
    elif storage.endswith('.db3') and os.path.isfile(storage):
        try:
            for topic, msgtype, stamp, raw in _sqlite_rows(storage):
                if topic in out:
                    out[topic].append(typestore.deserialize_cdr(raw, msgtype))
                    stamps.append(stamp)
        except Exception as err:
            recovered_error = err
    counts = ', '.join(f'{tp}: {len(v)}' for tp, v in out.items())
    span = (f' covering {(max(stamps) - min(stamps)) * 1e-9:.3f} s' if stamps else '')
    what = (f'could read {sum(len(v) for v in out.values())} message(s){span} ({counts})'
            if stamps else 'no message could be read')
    msg = (f'bag {storage!r} is truncated or corrupt ({type(first_error).__name__}: {first_error}'
           + (f'; stopped at: {recovered_error}' if recovered_error else '') + f'); {what}'
           + ('; panto bag recover rebuilds an indexed bag from it' if storage.endswith('.mcap')
              else ''))
    if allow_partial and stamps:
        notes.append(msg)
        return out, notes
    err = RecordingError(msg)
    err.partial = out  # type: ignore[attr-defined]
    raise err from first_error


def _mcap_stream(path: str) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, msgtype, log_time ns, cdr bytes) of an mcap file read as a stream (no summary)."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    with open(path, 'rb') as fh:
        for rec in StreamReader(fh, skip_magic=False).records:
            if isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Channel):
                channels[rec.id] = (rec.topic, rec.schema_id)
            elif isinstance(rec, Message):
                topic, sid = channels[rec.channel_id]
                yield topic, schemas.get(sid, ''), int(rec.log_time), bytes(rec.data)


def _sqlite_rows(path: str) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, msgtype, timestamp ns, cdr bytes) rows of a rosbag2 sqlite3 file, until damage."""
    import sqlite3
    con = sqlite3.connect(f'file:{path}?mode=ro', uri=True)
    try:
        topics = {tid: (name, typ) for tid, name, typ in
                  con.execute('SELECT id, name, type FROM topics')}
        for tid, stamp, data in con.execute('SELECT topic_id, timestamp, data FROM messages '
                                            'ORDER BY id'):
            name, typ = topics[tid]
            yield name, typ, int(stamp), bytes(data)
    finally:
        con.close()


def _stamp(msg: Any) -> float:
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


def _align(t: np.ndarray, ts: np.ndarray, y: np.ndarray, what: str, where: str,
           notes: list[str]) -> np.ndarray:
    """Values y(ts) at the times t: exact where the stamps agree, else linear interpolation."""
    if ts.size == 0:
        raise DataError(f'{where}: topic of {what} holds no message')
    order = np.argsort(ts, kind='stable')
    ts, y = ts[order], y[order]
    if ts.size == t.size and np.allclose(ts, t, rtol=0.0, atol=1e-7):
        return y
    if ts[-1] < t[0] or ts[0] > t[-1]:
        raise DataError(f'{where}: {what} stamps ({ts[0]:.3f}-{ts[-1]:.3f} s) do not overlap the '
                        f'kinematics ({t[0]:.3f}-{t[-1]:.3f} s)')
    notes.append(f'{what} interpolated onto the kinematics stamps')
    return np.interp(t, ts, y)


def read_damper_bag(path: str | os.PathLike[str], allow_partial: bool = False) -> DamperRecording:
    """Read and validate a damper record from a rosbag2 (topics in the module docstring)."""
    from panto_ros.middleware import topics as tp
    path = os.fspath(path)
    names = [tp.DAMPER_KINEMATICS.name, tp.DAMPER_FORCE.name, tp.BENCH_TEMPERATURE.name]
    msgs, notes = read_bag_messages(path, names, allow_partial=allow_partial)
    kin, frc, tmp = (msgs[n] for n in names)
    if not kin:
        raise DataError(f'bag {path!r}: missing topic {tp.DAMPER_KINEMATICS.name} (the stroke x)')
    if not frc:
        raise DataError(f'bag {path!r}: missing topic {tp.DAMPER_FORCE.name} (the force)')
    first = kin[0]
    if 'x' not in list(first.name):
        raise DataError(f'bag {path!r}: {tp.DAMPER_KINEMATICS.name} has names {list(first.name)}; '
                        "expected 'x' (stroke from mid-stroke)")
    ix = list(first.name).index('x')
    t = np.array([_stamp(m) for m in kin])
    x = np.array([float(m.position[ix]) for m in kin])
    has_v = all(len(m.velocity) > ix for m in kin)
    xdot = np.array([float(m.velocity[ix]) for m in kin]) if has_v else None
    t_f = np.array([_stamp(m) for m in frc])
    F = np.array([float(m.wrench.force.z) for m in frc])
    order = np.argsort(t, kind='stable')
    t, x = t[order], x[order]
    xdot = xdot[order] if xdot is not None else None
    force = _align(t, t_f, F, 'force', f'bag {path!r}', notes)
    temperature = None
    if tmp:
        t_T = np.array([_stamp(m) for m in tmp])
        T = np.array([float(m.temperature) for m in tmp])
        temperature = np.interp(t, np.sort(t_T), T[np.argsort(t_T, kind='stable')])
    return damper_recording(t - t[0], x, force, xdot, temperature, source=path, fmt='rosbag2',
                            notes=notes)


def read_damper_recording(path: str | os.PathLike[str], allow_partial: bool = False) -> DamperRecording:
    """Read a damper record from a CSV file or a rosbag2 (folder or storage file).

    Raises
    ------
    DataError
        Missing file, unusable data (see :func:`validate_damper`).
    RecordingError
        A bag that cannot be read to its end (unless ``allow_partial``).
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise DataError(f'{path!r}: no such file or bag folder')
    if is_bag(path):
        return read_damper_bag(path, allow_partial=allow_partial)
    return read_damper_csv(path)


# ---------------------------------------------------------------------------------------------
# pantograph level

def _pantograph_csv(path: str) -> dict[str, Any]:
    cols = read_csv_columns(path, PANTOGRAPH_COLUMNS)
    if 't' not in cols:
        raise DataError(f'CSV {path!r}: missing column \'t\' (found: {", ".join(cols)})')
    if 'contact_force' not in cols and 'collector_height' not in cols:
        raise DataError(f'CSV {path!r}: missing column: neither contact_force nor collector_height')
    for name, y in cols.items():
        _finite(name, y, cols['t'] if name != 't' else None, f'CSV {path!r}')
    run: dict[str, Any] = {'t': cols['t'], 'contact_force': cols.get('contact_force'),
                           'collector_height': cols.get('collector_height'), 'source': path}
    if 'speed_kmh' in cols:
        v = cols['speed_kmh']
        if np.ptp(v) > 1.0:
            raise DataError(f'CSV {path!r}: speed_kmh varies by {np.ptp(v):.3g} km/h; a run is at '
                            'one speed')
        run['speed_kmh'] = float(np.median(v))
    return run


def _unique_sorted(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Samples in stamp order, one per stamp (a re-sent sample repeats its stamp)."""
    order = np.argsort(t, kind='stable')
    t, y = t[order], y[order]
    keep = np.concatenate(([True], np.diff(t) > 0.0)) if t.size else np.zeros(0, bool)
    return t[keep], y[keep]


def _time_notes(what: str, t: np.ndarray, notes: list[str]) -> None:
    """Notes on a late start (sim time) and on gaps of one topic's stamps."""
    if t.size < 3:
        return
    dt = np.diff(t)
    h = float(np.median(dt))
    if t[0] < SIM_TIME_LIMIT and t[0] > 1.5 * h:
        notes.append(f'{what} starts at t = {t[0]:.4g} s sim time: the bag holds no sample of '
                     f'the first {t[0]:.4g} s (about {int(round(t[0] / h))} samples; the recorder '
                     'started late?)')
    gaps = dt > 1.5 * h
    if gaps.any():
        k = int(np.argmax(dt))
        missing = int(round(float(np.sum(dt[gaps])) / h)) - int(gaps.sum())
        notes.append(f'{what} has {int(gaps.sum())} gap(s), {missing} sample(s) missing in all; '
                     f'the largest {dt[k]:.4g} s at t = {t[k]:.6g} s')


def _pantograph_bag(path: str, allow_partial: bool) -> dict[str, Any]:
    from panto_ros.analysis.bagtools import bag_custom_data
    from panto_ros.middleware import topics as tp
    names = [tp.CONTACT_FORCE.name, tp.HEAD_STATE.name]
    msgs, notes = read_bag_messages(path, names, allow_partial=allow_partial)
    cf, hs = msgs[names[0]], msgs[names[1]]
    if not cf and not hs:
        raise DataError(f'bag {path!r}: missing topics {names[0]} and {names[1]} (neither the '
                        'contact force nor the collector height was recorded)')
    where = f'bag {path!r}'
    run: dict[str, Any] = {'source': path, 'notes': notes, 'contact_force': None,
                           'collector_height': None}
    series = {}
    if cf:
        series['contact force'] = _unique_sorted(np.array([_stamp(m) for m in cf]),
                                                 np.array([float(m.wrench.force.z) for m in cf]))
    else:
        notes.append(f'topic {names[0]} has no message: no contact force (collector height only)')
    if hs:
        iy = list(hs[0].name).index('y_h') if 'y_h' in list(hs[0].name) else 0
        series['collector height'] = _unique_sorted(np.array([_stamp(m) for m in hs]),
                                                    np.array([float(m.position[iy]) for m in hs]))
    else:
        notes.append(f'topic {names[1]} has no message: no collector height (contact force only)')
    for what, (ts, _) in series.items():
        _time_notes(what, ts, notes)
    # the time base: the head's stamps (else the force's), cut to the span every topic covers
    t, y = series.get('collector height', series.get('contact force'))
    lo = max(ts[0] for ts, _ in series.values())
    hi = min(ts[-1] for ts, _ in series.values())
    if hi <= lo:
        raise DataError(f'{where}: the contact force and the collector height cover disjoint '
                        'time spans')
    keep = (t >= lo - 1e-9) & (t <= hi + 1e-9)
    if not keep.all():
        notes.append(f'topics cover different spans: only the common {lo:.4g}-{hi:.4g} s is used '
                     f'({int((~keep).sum())} sample(s) outside it dropped)')
    t = t[keep]
    if 'collector height' in series:
        run['collector_height'] = y[keep]
        if 'contact force' in series:
            run['contact_force'] = _align(t, *series['contact force'], 'contact force', where,
                                          notes)
    else:
        run['contact_force'] = y[keep]
    if t[0] >= SIM_TIME_LIMIT:
        notes.append(f'stamps are wall-clock times ({t[0]:.6g} s), not sim time: t is counted '
                     'from the first sample, which need not be the scenario command')
        t = t - t[0]
    run['t'] = t
    lost = bag_custom_data(Path(path)).get('panto_ros.lost_steps', '0')
    if lost not in ('0', ''):
        notes.append(f'the recorder reported {lost} step(s) lost while recording')
    for note in notes:
        _log.warning(f'{where}: {note}')
    return run


def read_pantograph_runs(path: str | os.PathLike[str], scenario: str | None = None,
                         speed_kmh: float | None = None,
                         allow_partial: bool = False) -> list[dict[str, Any]]:
    """Read pantograph runs for ``diagnose_pantograph``.

    Parameters
    ----------
    path : path-like
        A ``runs.yaml`` index (or a folder holding one), a single CSV, or a bag folder.
    scenario : str, optional
        Scenario of a single CSV or bag ('raising', 'operating', 'lowering'; required then).
    speed_kmh : float, optional
        Speed of a single CSV without a ``speed_kmh`` column, or of a bag [km/h].

    Returns
    -------
    list of dict
        ``{'scenario', 'speed_kmh', 't', 'contact_force', 'collector_height', 'source'}``;
        scenario-level checks (units, speeds, start time) are made by ``validate_runs`` of
        :mod:`panto_ros.analysis.diagnose_pantograph`.

    Raises
    ------
    DataError, RecordingError
    """
    import yaml
    path = os.fspath(path)
    if not os.path.exists(path):
        raise DataError(f'{path!r}: no such file or folder')
    if os.path.isdir(path) and os.path.exists(os.path.join(path, 'runs.yaml')):
        path = os.path.join(path, 'runs.yaml')
    if path.endswith(('.yaml', '.yml')):
        try:
            with open(path, encoding='utf-8') as fh:
                index = yaml.safe_load(fh)
        except (OSError, yaml.YAMLError) as err:
            raise DataError(f'runs index {path!r}: {err}') from err
        if not isinstance(index, Mapping) or index.get('kind') != RUNS_FILE_KIND:
            raise DataError(f'runs index {path!r}: expected kind: {RUNS_FILE_KIND}')
        entries = index.get('runs')
        if not isinstance(entries, list) or not entries:
            raise DataError(f'runs index {path!r}: expected a non-empty list under runs')
        base = os.path.dirname(path)
        out = []
        for k, e in enumerate(entries):
            if not isinstance(e, Mapping) or 'file' not in e or 'scenario' not in e:
                raise DataError(f'runs index {path!r}: entry {k} needs file and scenario')
            target = os.path.join(base, str(e['file']))
            run = (_pantograph_bag(target, allow_partial) if is_bag(target)
                   else _pantograph_csv(target))
            run['scenario'] = e['scenario']
            if 'speed_kmh' in e:
                run['speed_kmh'] = float(e['speed_kmh'])
            out.append(run)
        return out
    if os.path.isdir(path) and not is_bag(path):
        found = sorted(os.listdir(path))
        listing = ', '.join(found[:6]) + (', ...' if len(found) > 6 else '') or 'nothing'
        raise DataError(f'{path!r}: no runs.yaml in this folder (and it is not a rosbag2 bag: no '
                        f'metadata.yaml or .mcap/.db3 file); found {listing}.  Pantograph runs '
                        f'need a runs.yaml index (kind: {RUNS_FILE_KIND}, runs: [{{file, '
                        'scenario, speed_kmh}]}, as panto synth --level pantograph writes), or '
                        'give one CSV or bag with --scenario')
    if scenario is None:
        raise DataError(f'{path!r}: a single run (one CSV or bag, no runs.yaml) needs its '
                        'scenario: --scenario raising | operating | lowering')
    run = _pantograph_bag(path, allow_partial) if is_bag(path) else _pantograph_csv(path)
    run['scenario'] = scenario
    if speed_kmh is not None:
        run['speed_kmh'] = float(speed_kmh)
    run.setdefault('speed_kmh', 0.0 if scenario != 'operating' else None)
    return [run]
