"""``panto view``: the panto topics live, for Foxglove and for a browser page, read-only.

One process, one port (default ``127.0.0.1:8765``):

* ``ws://HOST:PORT`` with subprotocol ``foxglove.websocket.v1`` -- the Foxglove WebSocket
  protocol (:mod:`panto_ros.view.foxglove`): one channel per topic with its ROS 2 schema, the
  CDR bytes forwarded unchanged. Foxglove or Lichtblick connect to it and plot.
* ``http://HOST:PORT/`` -- a self-contained page (``static/``: uPlot vendored from the npm
  registry, no CDN) with strip charts fed by ``ws://HOST:PORT/live`` (JSON, :mod:`.page`).

Data path: the node (:func:`panto_ros.middleware.create_node`, either backend) subscribes to
every topic raw -- like recorder_node, no decoding in the receive callback, which only appends
``(receive time, bytes)`` to a per-topic deque. By default the readers are best effort and keep
one sample (depth 1), and the main thread takes them once per tick, so the newest sample of each topic is all the
process ever handles; ``--full-rate`` spins deep readers for every sample. An asyncio thread
ticks at ``--rate`` (50 Hz): it hands each Foxglove subscriber what arrived since the last tick
and decodes the newest sample per topic for the page. The process runs at nice +5. Every client has
a bounded send queue: a slow client loses frames (counted, warned once), never the node.

Read-only by construction: the node creates no publisher, the Foxglove server offers no
capability (client publish, parameters, services), the HTTP side serves only GET of the page's
files. Bound to 127.0.0.1 unless ``--host`` names another address (then a warning: anyone who
can reach that address sees the data).
"""
from __future__ import annotations

import argparse
import asyncio
import collections
import json
import logging
import os
import sys
import threading
import time
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from panto_ros.errors import ParameterError, PantoError
from panto_ros.middleware import topics as topic_table
from panto_ros.middleware.base import MessageInfo, QosProfile, create_node
from panto_ros.nodes.recorder_node import _subscription_qos, parse_topic_list
from panto_ros.view import foxglove, page

__all__ = ['add_arguments', 'main', 'ViewServer', 'DEFAULT_PORT', 'host_warning', 'cpus_apart']

log = logging.getLogger('panto_ros.view')

DEFAULT_PORT = 8765            # the port Foxglove's "Foxglove WebSocket" connection proposes
STATIC = Path(__file__).with_name('static')
#: Frames queued per client before new ones are dropped (1 s at 50 Hz for 14 topics, x7).
CLIENT_QUEUE = 5000
#: Messages kept per topic between two ticks with --full-rate (20 ms at 1 kHz is 20).
FULL_RATE_BACKLOG = 2000
#: The viewer yields the CPU to every node of the graph (nice value added at start).
VIEW_NICE = 5
_CONTENT_TYPES = {'.html': 'text/html; charset=utf-8', '.js': 'text/javascript; charset=utf-8',
                  '.css': 'text/css; charset=utf-8', '.txt': 'text/plain; charset=utf-8'}


class _Client:
    """One connected WebSocket client and its bounded send queue."""

    def __init__(self, ws: Any, kind: str) -> None:
        self.ws, self.kind = ws, kind
        self.queue: asyncio.Queue = asyncio.Queue(CLIENT_QUEUE)
        self.subs: dict[int, int] = {}          # channel id -> subscription id
        self.dropped = 0

    def put(self, frame: Any) -> None:
        try:
            self.queue.put_nowait(frame)
        except asyncio.QueueFull:
            if not self.dropped:
                log.warning(f'{self.kind} client {self.ws.remote_address}: too slow, dropping frames')
            self.dropped += 1

    async def writer(self) -> None:
        try:
            while True:
                await self.ws.send(await self.queue.get())
        except Exception as err:  # noqa: BLE001 - the connection closed: the handler ends it
            log.debug(f'{self.kind} client {self.ws.remote_address}: {err}')


class ViewServer:
    """The WebSocket/HTTP side: channels, clients, the tick; runs in its own asyncio thread.

    Parameters
    ----------
    recorded : list of RecordedTopic
        Topics (name, type, qos) to serve, one channel each.
    host, port : str, int
        Bind address; port 0 picks a free one (see :attr:`port` after :meth:`start`).
    rate_hz : float
        Tick rate: page updates and, without ``full_rate``, the Foxglove channels' rate [Hz].
    full_rate : bool
        Forward every message to Foxglove subscribers (flushed each tick).
    model_force_topic : str
        Topic of the virtual model's damper force (HIL comparison); '' = none.
    """

    def __init__(self, recorded: Sequence[Any], host: str, port: int, rate_hz: float = 50.0,
                 full_rate: bool = False, model_force_topic: str = '') -> None:
        self.channels = foxglove.make_channels([(t.name, t.type) for t in recorded])
        self.by_id = {c.id: c for c in self.channels}
        self.host, self.port, self.rate_hz, self.full_rate = host, port, rate_hz, full_rate
        depth = FULL_RATE_BACKLOG if full_rate else 1
        self.inbox: dict[int, collections.deque] = {c.id: collections.deque(maxlen=depth)
                                                    for c in self.channels}
        from rosbags.typesys import Stores, get_typestore
        self._store = get_typestore(Stores.ROS2_JAZZY)
        self._extract = page.extractors(model_force_topic)
        self._sim_t: float | None = None
        self._clients: set[_Client] = set()
        self._session = uuid.uuid4().hex
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._thread: threading.Thread | None = None
        self._started = threading.Event()
        self._error: BaseException | None = None
        self.ticks = 0

    # -- receive side (the node's spinning thread) -----------------------------------------------
    def callback(self, channel_id: int):
        """The raw subscription callback of one channel: append, nothing else."""
        box = self.inbox[channel_id]

        def on_message(data: bytes, info: MessageInfo) -> None:
            box.append((info.received_timestamp_ns, bytes(data)))
        return on_message

    # -- lifecycle -------------------------------------------------------------------------------
    def start(self, timeout_s: float = 10.0) -> None:
        """Start the asyncio thread and bind; raise PantoError if the address cannot be bound."""
        self._thread = threading.Thread(target=self._run, name='panto-view', daemon=True)
        self._thread.start()
        if not self._started.wait(timeout_s) or self._error is not None:
            raise PantoError(f'panto view: cannot serve on {self.host}:{self.port}: {self._error}')

    def stop(self) -> None:
        """Close every connection and the server, join the thread (idempotent)."""
        if self._loop is not None and self._stop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self._stop.set)
        if self._thread is not None:
            self._thread.join(10.0)

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as err:  # noqa: BLE001 - reported to start() or logged
            self._error = err
            self._started.set()
            log.error(f'panto view server stopped: {err}')

    async def _main(self) -> None:
        from websockets.asyncio.server import serve
        self._loop, self._stop = asyncio.get_running_loop(), asyncio.Event()
        async with serve(self._handler, self.host, self.port, process_request=self._http,
                         select_subprotocol=self._select, compression=None,
                         max_size=65536) as server:
            self.port = server.sockets[0].getsockname()[1]
            self._started.set()
            ticker = asyncio.create_task(self._ticker())
            await self._stop.wait()
            ticker.cancel()
            server.close()

    # -- HTTP: the page's files, GET only ------------------------------------------------------
    @staticmethod
    def _select(_connection: Any, offered: Sequence[str]) -> str | None:
        return foxglove.SUBPROTOCOL if foxglove.SUBPROTOCOL in offered else None

    def _http(self, connection: Any, request: Any) -> Any:
        if request.headers.get('Upgrade', '').lower() == 'websocket':
            return None                                   # WebSocket handshake proceeds
        method = getattr(request, 'method', 'GET')        # websockets >= 14 parses others
        if method != 'GET':
            response = connection.respond(405, f'{method} not allowed: this server is read-only\n')
            response.headers['Allow'] = 'GET'
            return response
        path = request.path.split('?', 1)[0]
        name = 'index.html' if path in ('/', '/index.html') else path[len('/static/'):] \
            if path.startswith('/static/') else ''
        file = STATIC / name
        if not name or '/' in name or name.startswith('.') or not file.is_file():
            return connection.respond(404, f'not found: {path}\n')
        response = connection.respond(200, '')
        response.body = file.read_bytes()
        headers = response.headers
        del headers['Content-Type'], headers['Content-Length']
        headers['Content-Type'] = _CONTENT_TYPES.get(file.suffix, 'application/octet-stream')
        headers['Content-Length'] = str(len(response.body))
        headers['Content-Security-Policy'] = ("default-src 'self'; connect-src 'self'; "
                                              "style-src 'self' 'unsafe-inline'; img-src 'self' data:")
        headers['X-Content-Type-Options'] = 'nosniff'
        headers['Cache-Control'] = 'no-store'
        return response

    # -- WebSocket sessions ----------------------------------------------------------------------
    async def _handler(self, ws: Any) -> None:
        if ws.subprotocol == foxglove.SUBPROTOCOL:
            kind = 'foxglove'
        elif ws.request.path.split('?', 1)[0] == '/live':
            kind = 'page'
        else:
            await ws.close(1002, f'use subprotocol {foxglove.SUBPROTOCOL} or the path /live')
            return
        client = _Client(ws, kind)
        if kind == 'foxglove':
            client.put(foxglove.server_info('panto_ros view', self._session))
            client.put(foxglove.advertise(self.channels))
        else:
            client.put(json.dumps({'hello': {'series': page.SERIES, 'texts': page.TEXTS,
                                             'rate_hz': self.rate_hz}}))
        self._clients.add(client)
        writer = asyncio.create_task(client.writer())
        try:
            async for message in ws:
                if kind != 'foxglove':
                    continue                               # the page only listens
                try:
                    op, items = foxglove.parse_client(message, self.by_id)
                except foxglove.ClientError as err:
                    client.put(foxglove.status(foxglove.STATUS_ERROR, str(err)))
                    continue
                if op == 'subscribe':
                    for sid, cid in items:
                        client.subs[cid] = sid
                else:
                    client.subs = {c: s for c, s in client.subs.items() if s not in items}
        except Exception as err:  # noqa: BLE001 - a broken connection ends only that client
            log.debug(f'client {ws.remote_address}: {err}')
        finally:
            self._clients.discard(client)
            writer.cancel()

    # -- the tick --------------------------------------------------------------------------------
    async def _ticker(self) -> None:
        period = 1.0 / self.rate_hz
        next_t = time.monotonic()
        while True:
            next_t += period
            await asyncio.sleep(max(0.0, next_t - time.monotonic()))
            if next_t < time.monotonic() - 1.0:              # fell far behind: do not catch up
                next_t = time.monotonic()
            self.tick()

    def tick(self) -> None:
        """Forward what arrived since the last tick to every client (asyncio thread)."""
        self.ticks += 1
        fresh: dict[int, list] = {}
        for cid, box in self.inbox.items():
            items = []
            while box:
                items.append(box.popleft())
            if items:
                fresh[cid] = items
        if not fresh:
            return
        frames = [c for c in self._clients if c.kind == 'foxglove' and c.subs]
        for client in frames:
            for cid, items in fresh.items():
                sid = client.subs.get(cid)
                if sid is not None:
                    for log_ns, data in (items if self.full_rate else items[-1:]):
                        client.put(foxglove.message_data(sid, log_ns, data))
        pages = [c for c in self._clients if c.kind == 'page']
        if pages:
            update = self._page_update(fresh)
            if update:
                text = json.dumps(update)
                for client in pages:
                    client.put(text)

    def _decode(self, cid: int, data: bytes) -> Any:
        return self._store.deserialize_cdr(data, self.by_id[cid].schema_name)

    def _page_update(self, fresh: dict[int, list]) -> dict:
        update: dict[str, dict] = {'series': {}, 'text': {}}
        for cid, items in fresh.items():
            extract = self._extract.get(self.by_id[cid].topic)
            if extract is None:
                continue
            try:
                part = extract(self._decode(cid, items[-1][1]))
            except Exception as err:  # noqa: BLE001 - a malformed sample must not stop the view
                log.warning(f'{self.by_id[cid].topic}: cannot decode a sample ({err})')
                continue
            for key in ('series', 'text'):
                update[key].update(part.get(key, {}))
        stamps = [p[0] for p in update['series'].values() if p[0] is not None]
        stamps += [i['t'] for i in update['text'].values() if i['t'] is not None]
        if stamps:
            self._sim_t = max(stamps + [self._sim_t or 0.0])
        for point in update['series'].values():
            if point[0] is None:
                point[0] = self._sim_t
        for item in update['text'].values():
            if item['t'] is None:
                item['t'] = self._sim_t
        update['series'] = {k: v for k, v in update['series'].items() if v[0] is not None}
        return update if update['series'] or update['text'] else {}


# -- the command -----------------------------------------------------------------------------------
def host_warning(host: str) -> str | None:
    """The warning for a bind address off the loopback interface (None for loopback ones)."""
    import ipaddress
    if host == 'localhost':
        return None
    try:
        if ipaddress.ip_address(host).is_loopback:
            return None
    except ValueError:
        pass                                        # a host name: cannot tell, so warn
    return (f'panto view: serving on {host}, not on loopback only: anyone who can reach this '
            'address sees the live data (read-only)')


def cpus_apart(loop_cpus: str) -> str:
    """The CPUs for the viewer: this machine's CPUs outside ``loop_cpus`` (a cpu-list), so the
    viewer never takes CPU time from the 1 kHz loops pinned there; '' (no pinning) when
    ``loop_cpus`` is empty or covers every CPU."""
    from panto_ros.middleware.base import parse_cpu_list
    if not loop_cpus:
        return ''
    free = sorted(set(os.sched_getaffinity(0)) - parse_cpu_list(loop_cpus))
    return ','.join(map(str, free))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``panto view``."""
    p.add_argument('--host', default='127.0.0.1',
                   help='bind address (default 127.0.0.1; another address only when asked: '
                        'everyone who reaches it sees the data)')
    p.add_argument('--port', type=int, default=DEFAULT_PORT, help='TCP port (0: a free one)')
    p.add_argument('--rate', type=float, default=50.0,
                   help='page updates and Foxglove channel rate [Hz] (newest sample per tick)')
    p.add_argument('--full-rate', action='store_true',
                   help='forward every message to Foxglove (the page stays at --rate)')
    p.add_argument('--topics', default='',
                   help="comma-separated topics (table names or name:pkg/msg/Type), or 'all' "
                        '(default: the page\'s topics, without the other 1 kHz ones)')
    p.add_argument('--model-force-topic', default='',
                   help='WrenchStamped topic with the virtual model\'s damper force, plotted '
                        'beside the measured F_d (HIL)')
    p.add_argument('--ready-file', default='', help='write {"port": N} here once serving')


def serve(args: argparse.Namespace) -> int:
    """Run ``panto view`` until SIGINT/SIGTERM."""
    if not 0 <= args.port <= 65535:
        raise ParameterError('port', args.port, 'must be 0..65535')
    if not 1.0 <= args.rate <= 1000.0:
        raise ParameterError('rate', args.rate, 'must be within 1..1000 Hz')
    entries = [spec.name for spec in topic_table.TOPICS] if args.topics.strip() == 'all' else \
        [e for e in args.topics.split(',') if e.strip()] or list(page.DEFAULT_TOPICS)
    if args.model_force_topic:
        entries.append(f'{args.model_force_topic}:geometry_msgs/msg/WrenchStamped')
    recorded = parse_topic_list(entries)
    logging.getLogger('websockets').setLevel(logging.WARNING)     # not a line per HTTP request
    warning = host_warning(args.host)
    if warning:
        log.warning(warning)
    os.nice(VIEW_NICE)
    node = create_node('panto_view', args=[])
    server = ViewServer(recorded, args.host, args.port, args.rate, args.full_rate,
                        args.model_force_topic)
    # Decimated (default): best-effort readers of depth 1, taken once per tick -- the middleware
    # keeps only the newest sample of each topic, so the process handles ~rate samples per topic
    # and second instead of 1000, and the publishers keep no acknowledgement state for it (a
    # best-effort reader matches a reliable writer). --full-rate: deep readers with the
    # publishers' reliability, spun for every sample (as recorder_node).
    try:
        for channel, topic in zip(server.channels, recorded):
            qos = _subscription_qos(topic.qos, FULL_RATE_BACKLOG) if args.full_rate else \
                QosProfile(reliable=False, transient_local=False, depth=1)
            node.create_subscription(topic.type, topic.name, server.callback(channel.id),
                                     qos=qos, raw=True, with_info=True)
        server.start()
        host = f'[{args.host}]' if ':' in args.host else args.host
        node.logger.info(f'panto view: page http://{host}:{server.port}/ , Foxglove '
                         f'ws://{host}:{server.port} ({len(recorded)} topics, {args.rate:g} Hz)')
        if args.ready_file:
            tmp = args.ready_file + '.tmp'
            Path(tmp).write_text(json.dumps({'port': server.port}))
            os.replace(tmp, args.ready_file)
        if args.full_rate:
            node.spin()
        else:
            while node.ok():
                node.drain()
                time.sleep(1.0 / args.rate)
    finally:
        server.stop()
        node.shutdown()
    return 0


def main(args: argparse.Namespace) -> int:
    """``panto view`` (from :mod:`panto_ros.cli`)."""
    return serve(args)


def run(argv: Sequence[str] | None = None) -> int:
    """``python -m panto_ros.view [options]``: exit 2 on bad options, 1 on other errors."""
    from panto_ros.middleware.base import run_main
    parser = argparse.ArgumentParser(prog='panto view', description=__doc__.splitlines()[0])
    add_arguments(parser)
    logging.basicConfig(level=logging.INFO, format='%(levelname)s %(name)s: %(message)s')
    return run_main(lambda a: serve(parser.parse_args(a)), argv, name='panto view')


if __name__ == '__main__':  # pragma: no cover
    sys.exit(run())
