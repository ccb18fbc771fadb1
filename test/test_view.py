"""``panto view`` during a 5 s lockstep ``panto launch sim``: Foxglove protocol and the page.

Truth: the bag the recorder wrote in the same run, read with rosbags (an independent reader).

* A Foxglove WebSocket client written here from the protocol spec (foxglove/ws-protocol
  docs/spec.md: serverInfo, advertise, subscribe, binary Message Data opcode 0x01 = uint32
  subscription id, uint64 log time, payload), not from the server's code: every payload must be
  byte-identical with a message of the same topic in the bag, and decoding it with a type store
  built only from the *advertised schema text* (ros2msg) must give the bag's values.
* Headless Chromium (Debian ``chromium``) driven over the DevTools protocol opens the page during
  the run; the charts must update while the run goes on, every plotted point and the read-outs
  must equal the bag's value at that sim time; a screenshot is saved.
"""
from __future__ import annotations

import base64
import http.client
import json
import math
import os
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import pytest

import _dds_helpers as helpers

helpers.require_loopback()

pytest.importorskip('websockets')
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore, get_types_from_msg  # noqa: E402
from websockets.sync.client import connect  # noqa: E402

from panto_ros.middleware import topics  # noqa: E402

SUBPROTOCOL = 'foxglove.websocket.v1'
CHROMIUM = shutil.which('chromium') or shutil.which('chromium-browser')
CHROME_FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
                '--disable-component-update', '--disable-sync', '--no-first-run',
                '--remote-debugging-port=0', '--window-size=1200,1050']
#: What panto view serves by default (README "Live view"): the page's topics, temperature, e-stop.
DEFAULT_SERVED = (topics.CONTACT_FORCE, topics.DAMPER_FORCE, topics.DAMPER_KINEMATICS,
                  topics.SIM_STATUS, topics.SIM_TIMING, topics.BENCH_STATUS,
                  topics.BENCH_TEMPERATURE, topics.BENCH_FAULT, topics.BENCH_DELAY, topics.ESTOP)
#: Set to a path to keep the page's screenshot (docs/live_view.png was made so).
SCREENSHOT_ENV = 'PANTO_VIEW_SCREENSHOT'


# -- a Foxglove protocol client, from the spec ----------------------------------------------------
class FoxgloveClient(threading.Thread):
    """Connects, reads serverInfo + advertise, subscribes to every channel, collects frames."""

    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.ws = connect(url, subprotocols=[SUBPROTOCOL], max_size=None,
                          open_timeout=10).__enter__()
        self.server_info = json.loads(self.ws.recv(timeout=10))
        self.advertise = json.loads(self.ws.recv(timeout=10))
        self.channels = {c['id']: c for c in self.advertise['channels']}
        self.sub_to_channel = {1000 + cid: cid for cid in self.channels}
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': sid, 'channelId': cid} for sid, cid in self.sub_to_channel.items()]}))
        self.frames: list[tuple[str, int, bytes]] = []     # (topic, log time ns, payload)
        self.texts: list[dict] = []
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                msg = self.ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except Exception:  # noqa: BLE001 - connection closed at the end
                return
            if isinstance(msg, bytes):
                opcode, sid, log_ns = struct.unpack_from('<BIQ', msg)
                assert opcode == 1, f'unexpected binary opcode {opcode}'
                self.frames.append((self.channels[self.sub_to_channel[sid]]['topic'], log_ns,
                                    msg[13:]))
            else:
                self.texts.append(json.loads(msg))

    def close(self) -> None:
        self.stop.set()
        self.join(5)
        self.ws.close()


def store_from_schema(name: str, schema: str):
    """A rosbags type store built only from a ros2msg schema (main definition + MSG: blocks)."""
    store = get_typestore(Stores.EMPTY)
    blocks = schema.split('\n' + '=' * 80 + '\n')
    types = dict(get_types_from_msg(blocks[0], name))
    for block in blocks[1:]:
        head, _, body = block.partition('\n')
        assert head.startswith('MSG: '), head
        pkg, short = head[5:].strip().split('/')
        types.update(get_types_from_msg(body, f'{pkg}/msg/{short}'))
    store.register(types)
    return store


def plain(value):
    """Message -> nested plain Python (dataclass fields, arrays as lists) for comparison."""
    if hasattr(value, '__dataclass_fields__'):
        return {k: plain(getattr(value, k)) for k in value.__dataclass_fields__
                if not k.startswith('__')}
    if hasattr(value, 'tolist'):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


# -- a DevTools protocol client --------------------------------------------------------------------
class Browser:
    """Headless Chromium with a fresh profile, one page driven over CDP."""

    def __init__(self, profile: Path) -> None:
        # Its own process group, so that close() (also on a failed start) ends every chromium
        # process (zygote, renderers, GPU): a leaked headless browser kept a core busy here.
        self.proc = subprocess.Popen([CHROMIUM, *CHROME_FLAGS, f'--user-data-dir={profile}',
                                      'about:blank'], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, start_new_session=True)
        self.ws = None
        try:
            self._connect(profile)
        except BaseException:
            self.close()
            raise
        self._id = 0

    def _connect(self, profile: Path) -> None:
        port_file = profile / 'DevToolsActivePort'
        assert helpers.wait_until(   # written in two steps: wait for both lines (port, path)
            lambda: port_file.exists() and len(port_file.read_text().split()) >= 2, 30), \
            'chromium did not open its DevTools port'
        port = int(port_file.read_text().split()[0])
        pages: list = []

        def page_target() -> bool:
            with urllib.request.urlopen(f'http://127.0.0.1:{port}/json/list', timeout=5) as r:
                pages[:] = [t for t in json.load(r) if t['type'] == 'page']
            return bool(pages)
        assert helpers.wait_until(page_target, 20, 0.2)
        self.ws = connect(pages[0]['webSocketDebuggerUrl'], max_size=None,
                          open_timeout=10).__enter__()

    def call(self, method: str, **params):
        self._id += 1
        self.ws.send(json.dumps({'id': self._id, 'method': method, 'params': params}))
        while True:
            reply = json.loads(self.ws.recv(timeout=30))
            if reply.get('id') == self._id:
                assert 'error' not in reply, reply
                return reply['result']

    def eval(self, expression: str):
        result = self.call('Runtime.evaluate', expression=expression, returnByValue=True)
        assert 'exceptionDetails' not in result, result
        return result['result'].get('value')

    def close(self) -> None:
        try:
            if self.ws is not None:
                self.ws.close()
        finally:
            for sig, wait_s in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
                try:
                    os.killpg(self.proc.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    self.proc.wait(wait_s)
                    break
                except subprocess.TimeoutExpired:
                    continue


# -- the run ---------------------------------------------------------------------------------------
class LockstepGraph:
    """recorder, catenary, damper, then a 5 s lockstep sim_node, as in test_node_graph.py; the
    peers are started only once they said ready, and sim_node's lockstep watchdog is 10 s, so a
    loaded host slows the run instead of failing it (panto launch keeps the 1 s default)."""

    def __init__(self, out: Path) -> None:
        out.mkdir()
        self.out, self.bag, ready = out, out / 'bag', out / 'recorder_ready'
        self.procs = [self._start('recorder_node', f'bag_path:={self.bag}', f'ready_file:={ready}')]
        assert helpers.wait_until(ready.exists, 60), self._logs()
        for name in ('catenary_node', 'damper_node'):
            self.procs.append(self._start(name))
            assert helpers.wait_until(lambda: f'{name} ready' in (out / f'{name}.log').read_text(),
                                      60, 0.05), self._logs()
        self.sim = self._start('sim_node', 'duration:=5.0', 'mode:=lockstep',
                               'wait_for_subscribers:=1', 'lockstep_timeout_s:=10.0')

    def _start(self, name: str, *params: str) -> subprocess.Popen:
        argv = [sys.executable, '-m', f'panto_ros.nodes.{name}', '--ros-args']
        for p in params:
            argv += ['-p', p]
        log = open(self.out / f'{name}.log', 'w')
        return subprocess.Popen(argv, env=helpers.child_env(), stdout=log,
                                stderr=subprocess.STDOUT, cwd=str(helpers.REPO))

    def _logs(self) -> str:
        return '\n'.join(f.read_text()[-1500:] for f in sorted(self.out.glob('*.log')))

    def stop(self) -> None:
        """After sim_node's end: SIGINT to the peers, the recorder last; assert clean exits."""
        code = self.sim.wait(120)
        time.sleep(0.5)
        for p in reversed(self.procs):
            p.send_signal(signal.SIGINT)
            p.wait(30)
        assert code == 0 and self.procs[0].returncode == 0, self._logs()



@pytest.fixture(scope='module')
def run(tmp_path_factory):
    """Start panto view, connect both clients, run 5 s lockstep; return what everyone saw."""
    tmp = tmp_path_factory.mktemp('view')
    ready = tmp / 'ready.json'
    view = subprocess.Popen([sys.executable, '-m', 'panto_ros.view', '--port', '0',
                             '--ready-file', str(ready)], env=helpers.child_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=str(helpers.REPO))
    browser = client = None
    result: dict = {'tmp': tmp}
    try:
        assert helpers.wait_until(ready.exists, 30), helpers.stop(view)
        port = json.loads(ready.read_text())['port']
        result['port'] = port
        client = FoxgloveClient(f'ws://127.0.0.1:{port}')
        client.start()
        if CHROMIUM:
            browser = Browser(tmp / 'chromium-profile')
            browser.call('Page.navigate', url=f'http://127.0.0.1:{port}/')
            assert helpers.wait_until(
                lambda: browser.eval('!!(window.pantoView && window.pantoView.connected)'), 30,
                0.2), 'the page did not connect to /live'
        graph = LockstepGraph(tmp / 'run')
        updates = []                     # page updates seen while the run goes on
        while graph.sim.poll() is None:
            if browser is not None:
                updates.append(browser.eval('window.pantoView.updates'))
            time.sleep(0.5)
        graph.stop()
        time.sleep(0.5)                  # the last ticks reach the clients
        result['updates_during_run'] = updates
        if browser is not None:
            helpers.wait_until(lambda: browser.eval(   # the last update drawn (next animation frame)
                'window.pantoView.drawn.F_c === window.pantoView.points.F_c.length'), 5, 0.1)
            result['page'] = browser.eval('({points: window.pantoView.points, '
                                          'texts: window.pantoView.texts, '
                                          'drawn: window.pantoView.drawn, readouts: '
                                          'Array.from(document.querySelectorAll("#readouts tbody tr"))'
                                          '.map(tr => [tr.children[1].id, tr.children[1].textContent,'
                                          ' tr.children[1].dataset.value, tr.children[2].dataset.t])})')
            shot = base64.b64decode(browser.call('Page.captureScreenshot', format='png')['data'])
            (tmp / 'live_view.png').write_bytes(shot)
            result['screenshot'] = tmp / 'live_view.png'
            if os.environ.get(SCREENSHOT_ENV):
                Path(os.environ[SCREENSHOT_ENV]).write_bytes(shot)
        client.ws.send(json.dumps({'op': 'clientAdvertise', 'channels': [
            {'id': 1, 'topic': topics.ESTOP.name, 'encoding': 'cdr', 'schemaName': topics.ESTOP.type}]}))
        client.ws.send(b'\x01\x01\x00\x00\x00' + b'\x00' * 8)     # Client Message Data
        assert helpers.wait_until(lambda: len([t for t in client.texts if t.get('op') == 'status']) >= 2, 5)
        conn = http.client.HTTPConnection('127.0.0.1', port, timeout=5)
        conn.request('POST', '/', headers={'Content-Length': '0'})
        try:
            result['post_status'] = conn.getresponse().status
        except http.client.RemoteDisconnected:   # websockets 13 drops other methods unanswered
            result['post_status'] = None
        conn.close()
    finally:
        if client is not None:
            client.close()
        if browser is not None:
            browser.close()
        result['view_out'] = helpers.stop(view, 10)[0]
    result['client'] = client
    store = get_typestore(Stores.ROS2_JAZZY)
    bag: dict[str, list] = {}
    with Reader(tmp / 'run' / 'bag') as reader:
        for conn, _t, raw in reader.messages():
            bag.setdefault(conn.topic, []).append((bytes(raw), store.deserialize_cdr(raw, conn.msgtype)))
    result['bag'] = bag
    return result


def test_foxglove_channels_and_messages_match_the_bag(run):
    client, bag = run['client'], run['bag']
    assert client.server_info['op'] == 'serverInfo'
    assert not {'clientPublish', 'parameters', 'services'} & set(client.server_info['capabilities'])
    assert client.advertise['op'] == 'advertise'
    advertised = {c['topic']: c for c in client.channels.values()}
    assert set(advertised) == {spec.name for spec in DEFAULT_SERVED}
    for spec in DEFAULT_SERVED:
        ch = advertised[spec.name]
        assert (ch['encoding'], ch['schemaEncoding'], ch['schemaName']) == ('cdr', 'ros2msg', spec.type)
    received: dict[str, list] = {}
    for topic, log_ns, payload in client.frames:
        received.setdefault(topic, []).append((log_ns, payload))
    for spec in (topics.CONTACT_FORCE, topics.DAMPER_FORCE, topics.DAMPER_KINEMATICS,
                 topics.SIM_STATUS):
        got = received.get(spec.name, [])
        assert len(got) >= 20, (spec.name, len(got), run['view_out'][-2000:])
        by_bytes = {raw: msg for raw, msg in bag[spec.name]}
        schema_store = store_from_schema(spec.type, advertised[spec.name]['schema'])
        log_times = [t for t, _ in got]
        assert log_times == sorted(log_times)
        for _t, payload in got:
            assert payload in by_bytes, f'{spec.name}: a payload that is not in the bag'
            assert plain(schema_store.deserialize_cdr(payload, spec.type)) == \
                plain(by_bytes[payload])
    # read-only: client publishing and other ops are refused with an error status
    errors = [t for t in client.texts if t.get('op') == 'status' and t.get('level') == 2]
    assert len(errors) >= 2 and all('read-only' in e['message'] for e in errors), errors
    assert run['post_status'] in (405, None)           # never served


@pytest.mark.skipif(CHROMIUM is None, reason='chromium is not installed (Debian package chromium)')
def test_page_charts_update_and_show_the_bag_values(run):
    bag, page = run['bag'], run['page']
    updates = run['updates_during_run']
    assert len(updates) >= 3 and updates[-1] > updates[0], f'page did not update live: {updates}'

    def by_stamp(topic: str) -> dict[float, object]:
        return {m.header.stamp.sec + m.header.stamp.nanosec * 1e-9: m for _raw, m in bag[topic]}

    def lookup(table: dict[float, object], t: float):
        near = min(table, key=lambda s: abs(s - t))
        assert abs(near - t) < 1e-7, f'no bag message at sim time {t}'
        return table[near]

    values = {
        'F_c': (by_stamp(topics.CONTACT_FORCE.name), lambda m: m.wrench.force.z),
        'F_d': (by_stamp(topics.DAMPER_FORCE.name), lambda m: m.wrench.force.z),
        'x': (by_stamp(topics.DAMPER_KINEMATICS.name),
              lambda m: m.position[list(m.name).index('x')]),
    }
    for name, (table, field) in values.items():
        points = page['points'][name]
        assert len(points) >= 20, (name, len(points))
        assert page['drawn'][name] == len({t for t, _v in points})   # every stamp is charted
        for t, v in points:
            assert v == field(lookup(table, t)), (name, t, v)
        assert points[-1][0] > 4.0, 'the page did not follow the run to its end'
    readouts = {r[0]: r for r in page['readouts']}
    for name, (table, field) in values.items():
        _id, text, value, t = readouts[f'value-{name}']
        truth = field(lookup(table, float(t)))
        assert float(value) == truth
        number = float(text.split()[0]) / (1000.0 if name == 'x' else 1.0)
        assert math.isclose(number, truth, abs_tol=1e-3 if name != 'x' else 1e-6), (text, truth)
    status = lookup(by_stamp(topics.SIM_STATUS.name), page['texts']['sim']['t'])
    assert status.status[0].message in page['texts']['sim']['value']
    assert run['screenshot'].read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_launch_view_option_adds_the_viewer_process(tmp_path):
    """``panto launch --view [PORT]``: a viewer process after the recorder, normal scheduler."""
    import argparse

    from panto_ros import launcher
    parser = argparse.ArgumentParser()
    launcher.add_arguments(parser)
    plain_graph = launcher.build_graph(parser.parse_args(['sim']), str(tmp_path))
    assert 'view' not in [p.name for p in plain_graph]
    procs = launcher.build_graph(parser.parse_args(['sim', '--view', '--rt-priority', '30',
                                                    '--cpus', '0']), str(tmp_path))
    names = [p.name for p in procs]
    assert names[0] == 'recorder_node' and names[1] == 'view' and names[-1] == 'sim_node'
    view = procs[1]
    assert view.argv[1:] == ['-m', 'panto_ros.view', '--port', '8765']
    assert view.env.get('PANTO_RT_PRIORITY') == '0'        # not SCHED_FIFO
    others = sorted(os.sched_getaffinity(0) - {0})          # off the loops' CPU 0
    assert view.env.get('PANTO_CPUS', '') == ','.join(map(str, others))
    assert parser.parse_args(['sim', '--view', '9000']).view == 9000


def test_all_topics_another_loopback_address_and_bad_options(tmp_path):
    """``--topics all`` advertises the whole topic table on the address asked for (127.0.0.2,
    still loopback); a bad port is refused with exit 2 naming it; binding off loopback warns."""
    ready = tmp_path / 'ready.json'
    view = subprocess.Popen([sys.executable, '-m', 'panto_ros.view', '--port', '0', '--topics',
                             'all', '--host', '127.0.0.2', '--ready-file', str(ready)],
                            env=helpers.child_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=str(helpers.REPO))
    try:
        assert helpers.wait_until(ready.exists, 30)
        client = FoxgloveClient(f"ws://127.0.0.2:{json.loads(ready.read_text())['port']}")
        assert {c['topic'] for c in client.channels.values()} == {s.name for s in topics.TOPICS}
        client.ws.close()
    finally:
        out = helpers.stop(view, 10)[0]
    assert 'not on loopback' not in out
    bad = subprocess.run([sys.executable, '-m', 'panto_ros.view', '--port', '70000'],
                         env=helpers.child_env(), capture_output=True, text=True,
                         cwd=str(helpers.REPO), timeout=60)
    assert bad.returncode == 2 and 'port' in bad.stderr
    from panto_ros.view.server import host_warning    # no test binds off loopback
    for host in ('0.0.0.0', '192.168.1.5', '::', 'bench-pc.local'):
        assert 'not on loopback' in host_warning(host)
    for host in ('127.0.0.1', '127.0.0.2', '::1', 'localhost'):
        assert host_warning(host) is None
