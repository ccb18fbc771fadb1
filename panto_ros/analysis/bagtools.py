"""``panto bag check | recover``: is a rosbag2 MCAP bag complete, and rebuild one that is not.

A recorder killed with SIGKILL (or a host that lost power) leaves an MCAP file without its
summary section and no ``metadata.yaml``: indexed readers (``mcap``'s ``make_reader`` with
the summary, rosbags ``Reader``, ``ros2 bag info``) refuse it.  Every *complete* chunk of
such a file is still readable as a stream: recorder_node closes a chunk and flushes the file
every :data:`FLUSH_INTERVAL_S` (see :mod:`panto_ros.nodes.recorder_node`), so at most that
much plus what was still queued in the reader is lost.

:func:`recover_bag` reads the damaged file as a stream (``mcap.stream_reader``) up to the first
damage, and writes every message it could read, with its channel, type definition, offered QoS
and log time, into a new indexed MCAP bag with ``metadata.yaml`` (rosbags ``Writer``, rosbag2
metadata version 9).  The damaged file is kept beside it (``<name>.mcap.damaged``): nothing
already recorded is deleted.

:func:`check_bag` says what a bag holds and what it lacks: whether it opens indexed, the
messages per topic, each topic's sim-time span (header stamps, ``/clock``), the steps missing
inside a 1 kHz topic (gaps of its stamps), the topics that start late, and the expected topics
that are absent.  :class:`StepGaps` is the one home of that gap count; the recorder uses it live
to report losses on ``/panto/recorder/status``.

Usage
-----
``panto bag check runs/op1/bag`` (exit 0 complete, 1 damaged or incomplete, 2 not a bag);
``panto bag recover runs/op1/bag [--out DIR]``; ``--json`` prints the report as JSON.
"""
from __future__ import annotations

import argparse
import json
import os
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Sequence

from panto_ros.errors import DataError, RecordingError

__all__ = ['FLUSH_INTERVAL_S', 'HEADER_FIRST_TYPES', 'StepGaps', 'cdr_stamp_ns', 'check_bag', 'bag_custom_data',
           'recover_bag', 'BagReport', 'step_topics', 'add_arguments', 'main']

FLUSH_INTERVAL_S = 0.25
"""Wall time [s] after which recorder_node closes the open MCAP chunk and flushes the file:
what a SIGKILL can lose beyond the reader's queue (issue 13: at most 1 s)."""

HEADER_FIRST_TYPES = frozenset({
    'sensor_msgs/msg/JointState', 'geometry_msgs/msg/WrenchStamped',
    'diagnostic_msgs/msg/DiagnosticArray', 'sensor_msgs/msg/Temperature',
    'rosgraph_msgs/msg/Clock', 'std_msgs/msg/Header'})
"""Types whose CDR starts with a ``builtin_interfaces/Time`` (``header.stamp`` or ``clock``)."""

_TIME = struct.Struct('<iI')
_TIME_BE = struct.Struct('>iI')


def cdr_stamp_ns(data: bytes | memoryview) -> int | None:
    """The leading ``builtin_interfaces/Time`` of a CDR message [ns], without deserialising.

    Parameters
    ----------
    data : bytes
        Serialized message with its 4-byte encapsulation header (as rosbag2 stores it), of one
        of :data:`HEADER_FIRST_TYPES`.

    Returns
    -------
    int or None
        sec * 1e9 + nanosec, or None if the buffer is too short.
    """
    if len(data) < 12:
        return None
    sec, nsec = (_TIME if data[1] & 1 else _TIME_BE).unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


def step_topics() -> list[str]:
    """The 1 kHz topics of the topic table (one message per simulation step)."""
    from panto_ros.middleware import topics
    return [t.name for t in topics.TOPICS if t.rate == '1 kHz']


class StepGaps:
    """Steps missing from one topic, counted from its stamps (one message per step).

    The step h is the smallest positive stamp interval seen; an interval d > 1.5 h means
    round(d / h) - 1 steps are missing.  Repeated stamps (a lockstep request sent again, the
    10 Hz hold of the safe state) are duplicates, not gaps; a stamp going backwards is counted
    apart.  Memory is one counter entry per distinct interval.
    """

    def __init__(self) -> None:
        self.first: int | None = None
        self.last: int | None = None
        self.count = 0
        self.duplicates = 0
        self.backwards = 0
        self._intervals: Counter[int] = Counter()

    def add(self, stamp_ns: int) -> None:
        """Account one message stamped ``stamp_ns`` [ns]."""
        self.count += 1
        if self.last is None:
            self.first = self.last = stamp_ns
            return
        d = stamp_ns - self.last
        if d == 0:
            self.duplicates += 1
        elif d < 0:
            self.backwards += 1
        else:
            self._intervals[d] += 1
            self.last = stamp_ns

    @property
    def step_ns(self) -> int | None:
        """Estimated step [ns] (None before two distinct stamps)."""
        return min(self._intervals) if self._intervals else None

    def _gaps(self) -> list[tuple[int, int]]:
        h = self.step_ns
        if h is None:
            return []
        return [(d, n) for d, n in self._intervals.items() if d > 1.5 * h]

    @property
    def missing(self) -> int:
        """Steps missing between the first and the last stamp."""
        h = self.step_ns
        return sum(n * (round(d / h) - 1) for d, n in self._gaps()) if h else 0

    @property
    def largest_gap_s(self) -> float:
        """Longest interval between consecutive stamps [s] (0 without gaps)."""
        gaps = self._gaps()
        return max(d for d, _ in gaps) * 1e-9 if gaps else 0.0


# ---------------------------------------------------------------------------------------------
# reading a bag's storage file

def _storage_files(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    return sorted(p for p in path.iterdir() if p.suffix == '.mcap')


@dataclass
class _Stream:
    """What a stream read of an MCAP file found."""

    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, Any] = field(default_factory=dict)
    messages: int = 0
    error: str = ''
    summary: bool = False


def _stream_records(path: Path, result: _Stream) -> Iterator[Any]:
    """Schema/Channel/Message records of an MCAP file in file order, up to the first damage
    (``result.error`` says where it stopped)."""
    from mcap.records import Channel, Footer, Message, Schema, Statistics
    from mcap.stream_reader import StreamReader
    with path.open('rb') as fh:
        try:
            for rec in StreamReader(fh, skip_magic=False).records:
                if isinstance(rec, Schema):
                    result.schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    result.channels[rec.id] = rec
                elif isinstance(rec, Message):
                    if rec.channel_id in result.channels:
                        result.messages += 1
                        yield rec
                elif isinstance(rec, (Statistics, Footer)):
                    result.summary = True
        except Exception as err:  # noqa: BLE001 - the damage itself: EOF inside a record, CRC
            result.error = f'{type(err).__name__}: {err}'.strip()
    if not result.summary and not result.error:
        result.error = 'no summary section (the writer did not close the file)'


def _indexed_error(bag: Path) -> str:
    """'' if both indexed readers open the bag and read every message, else why not."""
    problems = []
    files = _storage_files(bag)
    if not files:
        return 'no .mcap file'
    try:
        from mcap.reader import make_reader
        for f in files:
            with f.open('rb') as fh:
                reader = make_reader(fh)
                summary = reader.get_summary()
                if summary is None or summary.statistics is None:
                    problems.append(f'{f.name}: no summary/index')
                    continue
                n = sum(1 for _ in reader.iter_messages())
                if n != summary.statistics.message_count:
                    problems.append(f'{f.name}: index promises {summary.statistics.message_count} '
                                    f'messages, {n} readable')
    except Exception as err:  # noqa: BLE001 - mcap raises several record/EOF errors
        problems.append(f'mcap reader: {type(err).__name__}: {err}')
    if bag.is_dir():
        if not (bag / 'metadata.yaml').is_file():
            problems.append('no metadata.yaml')
        else:
            try:
                from rosbags.rosbag2 import Reader
                with Reader(bag) as reader:
                    for _ in reader.messages():
                        pass
            except Exception as err:  # noqa: BLE001 - ReaderError and storage errors
                problems.append(f'rosbags reader: {type(err).__name__}: {err}')
    return '; '.join(problems)


# ---------------------------------------------------------------------------------------------
# check

@dataclass
class BagReport:
    """What :func:`check_bag` found.

    Attributes
    ----------
    path : str
    indexed : bool
        Opens in the indexed readers (mcap summary, rosbags ``Reader`` with ``metadata.yaml``).
    problem : str
        Why it does not ('' if it does).
    topics : dict
        Per topic: ``messages``, ``type``, and for stamped types ``first_s``/``last_s`` (sim
        time [s]), ``missing_steps`` and ``largest_gap_s`` (1 kHz topics), ``duplicates``.
    missing_topics : list of str
        Expected topics without any message.
    late_topics : dict
        Topic -> how much later [s] than the bag's earliest step stamp its first message is.
    custom_data : dict
        ``metadata.yaml`` custom data (recorder_node stores its loss counts there).
    """

    path: str
    indexed: bool
    problem: str
    topics: dict[str, dict[str, Any]]
    missing_topics: list[str]
    late_topics: dict[str, float]
    custom_data: dict[str, str] = field(default_factory=dict)
    read_error: str = ''

    @property
    def missing_steps(self) -> int:
        """Steps missing inside the step topics, summed over topics."""
        return sum(int(v.get('missing_steps', 0)) for v in self.topics.values())

    @property
    def complete(self) -> bool:
        """Indexed, no expected topic absent or late, no step missing."""
        return (self.indexed and not self.missing_topics and not self.late_topics
                and self.missing_steps == 0)

    def warnings(self) -> list[str]:
        """One sentence per problem, for a report or a log."""
        out = []
        if not self.indexed:
            out.append(f'bag is not indexed ({self.problem}); run panto bag recover')
        if self.read_error:
            out.append(f'reading stopped at damage: {self.read_error}')
        for t in self.missing_topics:
            out.append(f'topic {t} has no message')
        for t, late in self.late_topics.items():
            out.append(f'topic {t} starts {late:.3f} s after the first step of the bag '
                       f'({self.topics[t].get("first_s", float("nan")):.3f} s sim time)')
        for t, v in self.topics.items():
            if v.get('missing_steps'):
                out.append(f'topic {t} misses {v["missing_steps"]} step(s) inside its span '
                           f'(largest gap {v["largest_gap_s"]:.3f} s)')
        for k, v in self.custom_data.items():
            if k.startswith('panto_ros.lost') and v not in ('0', ''):
                out.append(f'recorder reported {k.split(".", 1)[1]} = {v}')
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {'path': self.path, 'indexed': self.indexed, 'problem': self.problem,
                'complete': self.complete, 'missing_steps': self.missing_steps,
                'missing_topics': self.missing_topics, 'late_topics': self.late_topics,
                'topics': self.topics, 'custom_data': self.custom_data,
                'read_error': self.read_error, 'warnings': self.warnings()}


def bag_custom_data(bag: Path) -> dict[str, str]:
    """``custom_data`` of a bag's metadata.yaml ({} without one)."""
    meta = bag / 'metadata.yaml' if bag.is_dir() else None
    if meta is None or not meta.is_file():
        return {}
    import yaml
    try:
        info = (yaml.safe_load(meta.read_text(encoding='utf-8')) or {}).get(
            'rosbag2_bagfile_information', {})
    except (OSError, yaml.YAMLError):
        return {}
    return {str(k): str(v) for k, v in (info.get('custom_data') or {}).items()}


def check_bag(path: str | os.PathLike[str], expected: Sequence[str] | None = None,
              late_tolerance_s: float = 0.0105) -> BagReport:
    """Describe a bag: indexed or not, and what it lacks (see :class:`BagReport`).

    Parameters
    ----------
    path : path-like
        Bag folder (or its .mcap file).
    expected : sequence of str, optional
        Topics that must hold messages (default: none; ``panto bag check --expect-sim`` passes
        the 1 kHz step topics a simulation run publishes).
    late_tolerance_s : float
        A step topic whose first stamp is later than the bag's earliest step stamp by more
        than this [s] starts late (default: ten 1 kHz steps and a half).

    Raises
    ------
    DataError
        Not a bag (no .mcap file).
    """
    bag = Path(path)
    if not bag.exists():
        raise DataError(f'{str(bag)!r}: no such bag folder or file')
    files = _storage_files(bag)
    if not files:
        if bag.is_dir() and any(p.suffix == '.db3' for p in bag.iterdir()):
            raise DataError(f'{str(bag)!r}: a sqlite3 bag; panto bag handles MCAP bags only')
        raise DataError(f'{str(bag)!r}: not an MCAP bag (no .mcap file)')
    problem = _indexed_error(bag)
    steps = set(step_topics())
    per: dict[str, StepGaps] = {}
    types: dict[str, str] = {}
    counts: Counter[str] = Counter()
    errors = []
    for f in files:
        s = _Stream()
        for rec in _stream_records(f, s):
            ch = s.channels[rec.channel_id]
            schema = s.schemas.get(ch.schema_id)
            msgtype = schema.name if schema is not None else ''
            types[ch.topic] = msgtype
            counts[ch.topic] += 1
            if msgtype in HEADER_FIRST_TYPES:
                stamp = cdr_stamp_ns(rec.data)
                if stamp is not None:
                    per.setdefault(ch.topic, StepGaps()).add(stamp)
        for ch in s.channels.values():
            schema = s.schemas.get(ch.schema_id)
            types.setdefault(ch.topic, schema.name if schema is not None else '')
        if s.error and problem:
            errors.append(f'{f.name}: {s.error}')
    topics: dict[str, dict[str, Any]] = {}
    for name in sorted(types):
        entry: dict[str, Any] = {'type': types[name], 'messages': counts[name]}
        g = per.get(name)
        if g is not None and g.first is not None:
            entry.update(first_s=g.first * 1e-9, last_s=g.last * 1e-9, duplicates=g.duplicates)
            if name in steps:
                entry.update(missing_steps=g.missing, largest_gap_s=g.largest_gap_s)
        topics[name] = entry
    step_firsts = {t: per[t].first for t in per if t in steps and per[t].first is not None}
    late: dict[str, float] = {}
    if step_firsts:
        t0 = min(step_firsts.values())
        late = {t: (v - t0) * 1e-9 for t, v in sorted(step_firsts.items())
                if (v - t0) * 1e-9 > late_tolerance_s}
    missing = [t for t in (expected or ()) if counts[t] == 0]
    return BagReport(str(bag), not problem, problem, topics, missing, late, bag_custom_data(bag),
                     '; '.join(errors))


# ---------------------------------------------------------------------------------------------
# recover

def recover_bag(path: str | os.PathLike[str], out: str | os.PathLike[str] | None = None
                ) -> dict[str, Any]:
    """Rebuild an indexed bag (with ``metadata.yaml``) from what a damaged MCAP file holds.

    Parameters
    ----------
    path : path-like
        The damaged bag folder (one .mcap file).
    out : path-like, optional
        Write the recovered bag there (a new folder) and leave ``path`` untouched.  Default: in
        place -- the damaged file is renamed ``<name>.mcap.damaged`` and the recovered file and
        ``metadata.yaml`` take its place.

    Returns
    -------
    dict
        ``{'path', 'messages', 'topics': {topic: count}, 'stopped_at': str, 'log_span_s',
        'damaged_file'}``.

    Raises
    ------
    DataError
        Not an MCAP bag, more than one storage file, ``out`` exists.
    RecordingError
        Nothing could be read, or the bag is already indexed (nothing to recover).
    """
    from rosbags.interfaces import Qos
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.metadata import parse_qos
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    bag = Path(path)
    if not bag.is_dir():
        raise DataError(f'{str(bag)!r}: not a bag folder')
    files = _storage_files(bag)
    if len(files) != 1:
        raise DataError(f'{str(bag)!r}: expected one .mcap file, found {len(files)}')
    if out is not None and Path(out).exists():
        raise DataError(f'{out}: exists already; recover into a new folder')
    if not _indexed_error(bag):
        raise RecordingError(f'{str(bag)!r} opens indexed already; nothing to recover')
    src = files[0]
    typestore = get_typestore(Stores.ROS2_JAZZY)
    target = Path(out) if out is not None else bag.parent / f'.{bag.name}.recovering'
    if target.exists():
        raise DataError(f'{target}: left over from an interrupted recovery; remove it first')
    s = _Stream()
    writer = Writer(target, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns: dict[int, Any] = {}
    counts: Counter[str] = Counter()
    first = last = None
    try:
        for rec in _stream_records(src, s):
            conn = conns.get(rec.channel_id)
            if conn is None:
                ch = s.channels[rec.channel_id]
                schema = s.schemas.get(ch.schema_id)
                msgtype = schema.name if schema is not None else ''
                if msgtype not in typestore.types and schema is not None \
                        and schema.encoding == 'ros2msg':
                    typestore.register(get_types_from_msg(schema.data.decode(), msgtype))
                qos: list[Qos] = []
                if ch.metadata.get('offered_qos_profiles'):
                    try:
                        qos = parse_qos(ch.metadata['offered_qos_profiles'])
                    except Exception:  # noqa: BLE001 - QoS is informative; keep the data
                        qos = []
                conn = conns[rec.channel_id] = writer.add_connection(
                    ch.topic, msgtype, typestore=typestore,
                    serialization_format=ch.message_encoding or 'cdr', offered_qos_profiles=qos)
            writer.write(conn, rec.log_time, rec.data)
            counts[conn.topic] += 1
            first = rec.log_time if first is None else min(first, rec.log_time)
            last = rec.log_time if last is None else max(last, rec.log_time)
        writer.set_custom_data('panto_ros.recovered_from', src.name)
        writer.set_custom_data('panto_ros.recovery_stopped_at', s.error or 'end of file')
        writer.close()
    except Exception:
        writer.close()
        raise
    if not counts:
        import shutil
        shutil.rmtree(target, ignore_errors=True)
        raise RecordingError(f'{str(src)!r}: no message could be read ({s.error})')
    damaged = src
    if out is None:
        damaged = src.with_name(src.name + '.damaged')
        os.replace(src, damaged)
        for f in target.iterdir():
            os.replace(f, bag / f.name)
        target.rmdir()
        result_path = bag
    else:
        result_path = target
    return {'path': str(result_path), 'messages': sum(counts.values()), 'topics': dict(counts),
            'stopped_at': s.error or 'end of file',
            'log_span_s': (last - first) * 1e-9 if first is not None else 0.0,
            'damaged_file': str(damaged)}


# ---------------------------------------------------------------------------------------------
# CLI

def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``panto bag``."""
    p.add_argument('action', choices=('check', 'recover'),
                   help='check: is the bag indexed and complete; recover: rebuild an indexed bag '
                        'from a damaged one (after a crash or kill -9)')
    p.add_argument('bag', help='rosbag2 folder (MCAP)')
    p.add_argument('--out', default=None,
                   help='recover: write the recovered bag into this new folder (default: in '
                        'place, the damaged file kept as *.mcap.damaged)')
    p.add_argument('--expect-sim', action='store_true',
                   help='check: every 1 kHz topic of a simulation run must be present')
    p.add_argument('--json', action='store_true', help='print the report as one JSON object')


def main(args: argparse.Namespace) -> int:
    """``panto bag``: exit 0 complete/recovered, 1 damaged or incomplete (check), 2 bad input."""
    if args.action == 'recover':
        result = recover_bag(args.bag, args.out)
        if args.json:
            print(json.dumps(result))
        else:
            print(f"recovered {result['messages']} messages "
                  f"({result['log_span_s']:.3f} s of log time) into {result['path']}; read "
                  f"stopped at: {result['stopped_at']}; damaged file kept: "
                  f"{result['damaged_file']}")
        return 0
    report = check_bag(args.bag, expected=step_topics() if args.expect_sim else None)
    if args.json:
        print(json.dumps(report.to_dict()))
    else:
        print(f"{report.path}: {'indexed' if report.indexed else 'NOT indexed'}, "
              f"{sum(v['messages'] for v in report.topics.values())} messages on "
              f"{sum(1 for v in report.topics.values() if v['messages'])} topics")
        for name, v in report.topics.items():
            span = (f", sim time {v['first_s']:.3f}-{v['last_s']:.3f} s" if 'first_s' in v else '')
            miss = (f", {v['missing_steps']} step(s) missing" if v.get('missing_steps') else '')
            print(f"  {name}: {v['messages']}{span}{miss}")
        for w in report.warnings():
            print(f'warning: {w}')
        print('complete' if report.complete else 'INCOMPLETE')
    return 0 if report.complete else 1
