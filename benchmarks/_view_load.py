"""``panto view`` as a load for a benchmark: the viewer process plus a Foxglove client subscribed
to every channel and a page (``/live``) client, both reading in threads of this process."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time


class ViewLoad:
    """Start ``python -m panto_ros.view --port 0`` with ``env`` and connect the two clients;
    ``send_signal``/``wait`` like a Popen (the benchmark stops it with its peers)."""

    def __init__(self, env: dict[str, str], timeout_s: float = 30.0) -> None:
        from websockets.sync.client import connect
        ready = os.path.join(tempfile.mkdtemp(prefix='panto_view_'), 'ready.json')
        self.proc = subprocess.Popen([sys.executable, '-m', 'panto_ros.view', '--port', '0',
                                      '--ready-file', ready], env=env)
        deadline = time.monotonic() + timeout_s
        while not os.path.exists(ready):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f'panto view did not start (exit {self.proc.poll()})')
            time.sleep(0.05)
        url = f"ws://127.0.0.1:{json.load(open(ready))['port']}"
        self.fox = connect(url, subprotocols=['foxglove.websocket.v1'], max_size=None).__enter__()
        self.fox.recv(timeout=10)
        channels = json.loads(self.fox.recv(timeout=10))['channels']
        self.fox.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': c['id'], 'channelId': c['id']} for c in channels]}))
        self.page = connect(url + '/live', max_size=None).__enter__()
        self.counts = {'foxglove_frames': 0, 'page_updates': 0}
        self.cpu0: float | None = None
        self.cpu_pct = float('nan')
        self.threads = [threading.Thread(target=self._read, args=(ws, key), daemon=True)
                        for ws, key in ((self.fox, 'foxglove_frames'), (self.page, 'page_updates'))]
        for t in self.threads:
            t.start()
        self.t0, self.cpu0 = time.monotonic(), self._cpu_s()

    def _cpu_s(self) -> float:
        """User + system CPU time of the viewer process so far [s] (/proc/PID/stat)."""
        with open(f'/proc/{self.proc.pid}/stat', encoding='ascii') as fh:
            fields = fh.read().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')

    def _read(self, ws, key: str) -> None:
        try:
            for _msg in ws:
                self.counts[key] += 1
        except Exception:  # noqa: BLE001 - closed at the end
            pass

    def send_signal(self, signum: int = signal.SIGINT) -> None:
        if self.cpu0 is not None and self.proc.poll() is None:
            self.cpu_pct = 100.0 * (self._cpu_s() - self.cpu0) / (time.monotonic() - self.t0)
        self.proc.send_signal(signum)

    def wait(self, timeout: float | None = None) -> int:
        return self.proc.wait(timeout)

    def summary(self) -> dict[str, float]:
        """Frames the clients received (the viewer really served) and the viewer's CPU [% of
        one CPU] from the clients' connection to the stop."""
        return dict(self.counts, cpu_pct=self.cpu_pct)
