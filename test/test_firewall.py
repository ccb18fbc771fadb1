"""The README's host firewall rule of a bench PC, run for real (issue 14 item 3).

Cyclone DDS binds its receive sockets to 0.0.0.0 whatever the configuration (README "Security
of a HIL setup"), so a bench PC relies on a host firewall: the README gives nftables commands
that drop every RTPS datagram not arriving on loopback. This test runs *those lines of the
README* (extracted from it, without ``sudo``) inside a network namespace made by the test -- the
"bench PC" -- joined by a veth pair to a second namespace, the "other host" (10.214.0.0/30,
addresses that exist only between the two namespaces; nothing reaches the machine's own
network). A UDP socket bound to 0.0.0.0 in the bench namespace stands for Cyclone's.

Truth: what the socket receives. Before the rule, an RTPS datagram from the other host arrives
(the attack path exists); with the rule it is dropped (and the rule's counter says so), while a
non-RTPS datagram from the same host and an RTPS datagram over loopback still arrive.
Skipped with the reason where the test cannot make namespaces (not root, no ``ip``/``nft``).
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
NFT, IP = shutil.which('nft'), shutil.which('ip')
SKIP = ('needs root' if os.geteuid() != 0 else
        'no nft (Debian package nftables)' if NFT is None else
        'no ip (Debian package iproute2)' if IP is None else None)
pytestmark = pytest.mark.skipif(SKIP is not None, reason=SKIP or '')

PORT = 7410                       # Cyclone's discovery port of domain 0
BENCH, OTHER = '10.214.0.2', '10.214.0.1'
#: An RTPS message header: "RTPS", version 2.1, vendor 1.16 (Cyclone), a GUID prefix.
RTPS = b'RTPS\x02\x01\x01\x10' + bytes(range(12))

RECEIVER = r'''
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(('0.0.0.0', int(sys.argv[1])))
s.settimeout(float(sys.argv[2]))
print('ready', flush=True)
try:
    while True:
        data, addr = s.recvfrom(2048)
        print(addr[0], data[:4].hex(), flush=True)
except socket.timeout:
    pass
'''
SENDER = r'''
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.sendto(bytes.fromhex(sys.argv[3]), (sys.argv[1], int(sys.argv[2])))
'''


def readme_nft_commands() -> list[list[str]]:
    """The ``sudo nft ...`` lines of the README's security section, as argument lists."""
    text = (REPO / 'README.md').read_text(encoding='utf-8')
    section = text.split('## Security of a HIL setup', 1)[1].split('\n## ', 1)[0]
    lines = [ln.strip()[len('sudo '):] for ln in section.splitlines()
             if ln.strip().startswith('sudo nft ')]
    assert len(lines) >= 3, lines
    import shlex
    return [shlex.split(ln) for ln in lines]


@pytest.fixture
def hosts():
    tag = uuid.uuid4().hex[:6]
    bench, other = f'panto_bench_{tag}', f'panto_other_{tag}'
    run = lambda *a: subprocess.run([IP, *a], check=True, capture_output=True, timeout=30)  # noqa: E731
    run('netns', 'add', bench)
    try:
        run('netns', 'add', other)
        run('link', 'add', f'po{tag}', 'netns', other, 'type', 'veth', 'peer', 'name',
            f'pb{tag}', 'netns', bench)
        for ns, dev, addr in ((other, f'po{tag}', OTHER), (bench, f'pb{tag}', BENCH)):
            run('-n', ns, 'addr', 'add', f'{addr}/30', 'dev', dev)
            run('-n', ns, 'link', 'set', dev, 'up')
            run('-n', ns, 'link', 'set', 'lo', 'up')
        yield bench, other
    finally:
        for ns in (bench, other):
            subprocess.run([IP, 'netns', 'del', ns], capture_output=True, timeout=30)


def _in(ns: str, *argv: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([IP, 'netns', 'exec', ns, *argv], capture_output=True, text=True,
                          timeout=30, **kw)


def _exchange(bench: str, other: str, sends: list[tuple[str, str, bytes]]) -> list[str]:
    """Start the receiver in ``bench``, send each (namespace, address, payload); what arrived."""
    rx = subprocess.Popen([IP, 'netns', 'exec', bench, sys.executable, '-c', RECEIVER, str(PORT),
                           '1.5'], stdout=subprocess.PIPE, text=True)
    try:
        assert rx.stdout.readline().strip() == 'ready'
        for ns, addr, payload in sends:
            r = _in({'bench': bench, 'other': other}[ns], sys.executable, '-c', SENDER, addr,
                    str(PORT), payload.hex())
            assert r.returncode == 0, r.stderr
        out, _ = rx.communicate(timeout=30)
    finally:
        if rx.poll() is None:
            rx.kill()
    return [ln for ln in out.splitlines() if ln]


def test_readme_rule_drops_remote_rtps_and_keeps_loopback(hosts) -> None:
    bench, other = hosts
    plain = b'ping'
    # the attack path exists without the rule
    assert _exchange(bench, other, [('other', BENCH, RTPS)]) == [f'{OTHER} {RTPS[:4].hex()}']
    for cmd in readme_nft_commands():
        r = _in(bench, NFT, *cmd[1:])
        assert r.returncode == 0, (cmd, r.stderr)
    got = _exchange(bench, other, [('other', BENCH, RTPS), ('other', BENCH, plain),
                                   ('bench', '127.0.0.1', RTPS)])
    assert got == [f'{OTHER} {plain.hex()}', f'127.0.0.1 {RTPS[:4].hex()}'], got
    ruleset = _in(bench, NFT, 'list', 'ruleset').stdout
    counter = re.search(r'counter packets (\d+)', ruleset)
    assert counter and int(counter.group(1)) == 1, ruleset
