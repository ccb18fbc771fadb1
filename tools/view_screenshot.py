#!/usr/bin/env python3
"""Make the README's picture of the live page: docs/live_view.png.

Starts ``panto view --model-force-topic /panto/damper/model_force``, a second damper_node (the
virtual model) remapped to that topic, headless Chromium on the page (the DevTools client of
test/test_view.py), then ``panto launch GRAPH --mode realtime --duration 12``; takes the
screenshot once the page has charted T_SHOT seconds of sim time (or the run ended). DDS on the
loopback-only configuration, domain of test/_dds_helpers.py.

Usage: ``PYTHONPATH=. python tools/view_screenshot.py [hil|sim] [T_SHOT] [OUT.png] [LAUNCH OPTIONS]``
(docs/live_view.png: ``sim 10 docs/live_view.png --realtime-timeout 0.5``, on a loaded host)
"""
import base64
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'test'), str(ROOT)]
import _dds_helpers as helpers  # noqa: E402

helpers.require_loopback()
from test_view import Browser  # noqa: E402


def main() -> None:
    graph = sys.argv[1] if len(sys.argv) > 1 else 'hil'
    t_shot = float(sys.argv[2]) if len(sys.argv) > 2 else 10.0
    out = Path(sys.argv[3]) if len(sys.argv) > 3 else ROOT / 'docs' / 'live_view.png'
    tmp = Path(tempfile.mkdtemp(prefix='panto_view_shot_'))
    env = helpers.child_env()
    procs = [subprocess.Popen([sys.executable, '-m', 'panto_ros.view', '--port', '0', '--ready-file',
                               str(tmp / 'ready'), '--model-force-topic', '/panto/damper/model_force'], env=env),
             subprocess.Popen([sys.executable, '-m', 'panto_ros.nodes.damper_node', '--ros-args', '-r',
                               '/panto/damper/force:=/panto/damper/model_force'], env=env)]
    browser = None
    try:
        assert helpers.wait_until((tmp / 'ready').exists, 60)
        port = json.loads((tmp / 'ready').read_text())['port']
        browser = Browser(tmp / 'profile')
        browser.call('Page.navigate', url=f'http://127.0.0.1:{port}/')
        assert helpers.wait_until(lambda: browser.eval('!!(window.pantoView && window.pantoView.connected)'), 30)
        run = subprocess.Popen([sys.executable, '-m', 'panto_ros.cli', 'launch', graph, '--mode', 'realtime',
                                '--duration', '12', '--out', str(tmp / 'run'), *sys.argv[4:]], env=env)
        while run.poll() is None and not browser.eval(
                f'((window.pantoView.points.F_c || []).slice(-1)[0] || [0])[0] > {t_shot}'):
            time.sleep(0.2)
        out.write_bytes(base64.b64decode(browser.call('Page.captureScreenshot', format='png')['data']))
        print(f'{out}: {json.dumps(browser.eval("window.pantoView.texts"))}')
        run.wait()
    finally:
        if browser is not None:
            browser.close()
        for p in procs:
            p.send_signal(signal.SIGINT)
            p.wait(20)


if __name__ == '__main__':
    main()
