"""CAN traces of bench runs: record every frame (candump-style), read, decode and replay them.

Recording (issue 13 item 6): :class:`CanTrace` writes every frame a
:class:`~panto_ros.bench.canio.CanEndpoint` sends and receives with python-can's
``can.Logger``, which picks the format by the file extension: ``.log`` (candump/canutils, the
default of ``panto launch hil``: ``(time) channel ID#DATA R|T``, replayable with ``canplayer``),
``.asc`` (Vector ASCII), ``.blf`` (Vector binary), ``.csv``, ``.trc`` (PEAK), ``.mf4`` (if
asammdf is installed).  The 1 kHz loop only appends the frame to a queue; a writer thread
formats and writes it every ``flush_s``, so file I/O never blocks the loop.  Sent frames are
marked ``is_rx=False`` with the host's send time (``time.time()``), received ones keep the
driver's timestamp.

Post-mortem: :func:`read_trace` (``can.LogReader``) returns the frames; :func:`decode_trace`
runs them through the bridge's own receive checks (:class:`~panto_ros.bench.codec.RxMonitor`:
DLC, CRC, alive counter, signal ranges) and returns the decoded frames; :func:`replay` sends
a trace's frames onto a bus (optionally at their recorded pace, ``can.MessageSync``), e.g. the
bench side of a recorded run into a :class:`~panto_ros.bench.bridge.BenchBridge`.

``python -m panto_ros.bench.trace TRACE`` prints a summary (frames per message, rejected frames
and why, faults reported by the bench).
"""
from __future__ import annotations

import argparse
from collections import Counter, deque
from dataclasses import dataclass
import json
import os
import re
import threading
import time
from typing import Any, Iterable, Sequence

import can

from panto_ros.errors import BenchInitializationError

#: Interval of the trace writer thread [s].
FLUSH_S = 0.05


class CanTrace(can.Listener):
    """Thread-safe, non-blocking trace writer around ``can.Logger(path)``.

    Parameters
    ----------
    path : str
        Output file; its extension chooses the format (see the module docstring).
    channel : str
        Channel name written for frames without one.

    Raises
    ------
    BenchInitializationError
        The file cannot be created or its extension is not a python-can log format.
    """

    def __init__(self, path: str, channel: str = '') -> None:
        self.path = os.fspath(path)
        self.channel = channel
        self.frames = 0
        self.error: str | None = None
        try:
            folder = os.path.dirname(os.path.abspath(self.path))
            os.makedirs(folder, exist_ok=True)
            self._writer = can.Logger(self.path)
        except (ValueError, OSError) as err:
            raise BenchInitializationError(f'CAN trace {self.path!r}: {err}') from err
        self._queue: deque[can.Message] = deque()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='can-trace', daemon=True)
        self._thread.start()

    def on_message_received(self, msg: can.Message) -> None:
        """A received frame (notifier thread)."""
        self._queue.append(msg)

    def sent(self, msg: can.Message) -> None:
        """A frame this endpoint sent (any thread)."""
        msg.is_rx = False
        if not msg.timestamp:
            msg.timestamp = time.time()
        if msg.channel is None:
            msg.channel = self.channel
        self._queue.append(msg)

    def _drain(self) -> None:
        queue = self._queue
        writer = self._writer
        while queue:
            msg = queue.popleft()
            if msg.channel is None:
                msg.channel = self.channel
            try:
                writer.on_message_received(msg)
                self.frames += 1
            except (OSError, ValueError) as err:   # disk full, closed file: keep the loop alive
                self.error = f'{type(err).__name__}: {err}'
                queue.clear()
                return

    def _run(self) -> None:
        while not self._stop.wait(FLUSH_S):
            self._drain()

    def stop(self) -> None:
        """Write what is queued and close the file (idempotent)."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(5.0)
        self._drain()
        try:
            self._writer.stop()
        except (OSError, ValueError) as err:   # pragma: no cover - close of a full disk
            self.error = f'{type(err).__name__}: {err}'


def read_trace(path: str) -> list[can.Message]:
    """Every frame of a trace file (``can.LogReader``; format by extension).

    Raises
    ------
    BenchInitializationError
        Missing file or unknown format.
    """
    if not os.path.isfile(path):
        raise BenchInitializationError(f'CAN trace {path!r}: no such file')
    try:
        with can.LogReader(path) as reader:
            return list(reader)
    except ValueError as err:
        raise BenchInitializationError(f'CAN trace {path!r}: {err}') from err


@dataclass(frozen=True)
class TracedFrame:
    """One frame of a trace after the receive checks."""

    timestamp: float
    direction: str          # 'rx' or 'tx' (as recorded by the endpoint that wrote the trace)
    arbitration_id: int
    name: str | None        # message name, None if rejected
    counter: int | None
    signals: dict[str, Any]
    fault: str              # why the receive checks rejected it ('' if accepted)


def decode_trace(messages: Iterable[can.Message], codec: Any = None,
                 max_counter_delta: int = 3) -> list[TracedFrame]:
    """Decode frames with the receive checks of the bridge (host frames) and bench (bench frames).

    Parameters
    ----------
    messages : iterable of can.Message
        E.g. :func:`read_trace`.
    codec : BenchCodec, optional
        Default: the installed ``config/bench.dbc``.
    max_counter_delta : int
        Alive-counter increments accepted (``watchdog.max_counter_delta``).
    """
    from panto_ros.bench.codec import BenchCodec, RxMonitor

    codec = codec or BenchCodec.load(None)
    monitors = {
        'bench': RxMonitor(codec, ('BENCH_FB1', 'BENCH_FB2', 'BENCH_HEARTBEAT', 'BENCH_ESTOP'),
                           max_counter_delta),
        'host': RxMonitor(codec, ('HOST_CMD', 'HOST_HEARTBEAT', 'HOST_ESTOP'), max_counter_delta),
    }
    host_ids = {codec.frame_id(n) for n in ('HOST_CMD', 'HOST_HEARTBEAT', 'HOST_ESTOP')}
    out = []
    for msg in messages:
        monitor = monitors['host' if msg.arbitration_id in host_ids else 'bench']
        frame = monitor.accept(msg)
        monitor.take_estop_request()
        direction = 'rx' if msg.is_rx else 'tx'
        if frame is None:
            out.append(TracedFrame(msg.timestamp, direction, msg.arbitration_id, None, None, {},
                                   monitor.last_fault or 'rejected'))
        else:
            out.append(TracedFrame(msg.timestamp, direction, msg.arbitration_id, frame.name,
                                   frame.counter, dict(frame.signals), ''))
    return out


def replay(messages: Iterable[can.Message], bus: can.BusABC, *, realtime: bool = False,
           ids: Iterable[int] | None = None) -> int:
    """Send frames onto ``bus`` (all, or only ``ids``); at the recorded pace if ``realtime``.

    Returns
    -------
    int
        Frames sent.
    """
    wanted = None if ids is None else set(ids)
    frames = [m for m in messages if not m.is_error_frame
              and (wanted is None or m.arbitration_id in wanted)]
    source: Iterable[can.Message] = can.MessageSync(frames, timestamps=True) if realtime else frames
    sent = 0
    for msg in source:
        bus.send(can.Message(arbitration_id=msg.arbitration_id, data=msg.data,
                             is_extended_id=msg.is_extended_id, dlc=msg.dlc))
        sent += 1
    return sent


def summary(frames: Sequence[TracedFrame]) -> dict[str, Any]:
    """Frames per message and direction, rejected frames by reason, bench faults seen."""
    from panto_ros.bench.codec import FAULT_SIGNALS

    per = Counter(f'{f.direction}:{f.name or hex(f.arbitration_id)}' for f in frames)
    rejected = Counter(re.split(r'[ :]', f.fault, maxsplit=1)[0] for f in frames if f.fault)
    bench_faults = sorted({n for f in frames if f.name == 'BENCH_FB2'
                           for n in FAULT_SIGNALS if f.signals.get(n)})
    span = (frames[-1].timestamp - frames[0].timestamp) if frames else 0.0
    return {'frames': len(frames), 'duration_s': span, 'per_message': dict(sorted(per.items())),
            'rejected': dict(rejected), 'bench_faults': bench_faults}


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m panto_ros.bench.trace TRACE``: JSON summary of a recorded bench run."""
    parser = argparse.ArgumentParser(prog='python -m panto_ros.bench.trace',
                                     description=main.__doc__)
    parser.add_argument('trace', help='.log / .asc / .blf / .csv / .trc file')
    args = parser.parse_args(argv)
    try:
        frames = decode_trace(read_trace(args.trace))
    except BenchInitializationError as err:
        parser.exit(2, f'error: {err}\n')
    print(json.dumps(summary(frames), indent=1))
    return 0


if __name__ == '__main__':  # pragma: no cover
    raise SystemExit(main())
