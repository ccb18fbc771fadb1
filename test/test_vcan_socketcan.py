"""The CAN bench tests again, on real SocketCAN (vcan0), in a qemu guest with a Debian kernel.

Our host kernel has no CAN, so ``tools/vcan_qemu/run.sh`` boots a small guest (no network
device) that has vcan and runs the same test modules there with
``PANTO_CAN_INTERFACE=socketcan PANTO_CAN_CHANNEL=vcan0``; on a host whose kernel has vcan the
script runs them directly. The guest's failure fails this test. It needs root and
qemu-system-x86 + cpio + kmod (``.ci/run`` installs them); elsewhere it is skipped, except in CI
(``CI`` set), where a missing prerequisite is a failure.
"""
from __future__ import annotations

import os
import shutil
import subprocess

import pytest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
GUEST_TESTS = ['test/vcan_guest_smoke_test.py', 'test/test_bench_bus.py']


def _missing() -> str:
    if os.geteuid() != 0:
        return 'needs root (chroot, mknod while building the guest)'
    for tool in ('qemu-system-x86_64', 'cpio', 'depmod'):
        if shutil.which(tool) is None:
            return f'{tool} not installed (apt-get install qemu-system-x86 cpio kmod)'
    return ''


@pytest.mark.can_bus
@pytest.mark.slow
def test_bench_tests_pass_on_real_socketcan_vcan0():
    missing = _missing()
    if missing:
        if os.environ.get('CI'):
            pytest.fail(f'SocketCAN tests cannot run in CI: {missing}')
        pytest.skip(missing)
    res = subprocess.run(['bash', os.path.join(ROOT, 'tools', 'vcan_qemu', 'run.sh'), '--timeout', '900']
                         + GUEST_TESTS, cwd=ROOT, capture_output=True, text=True, timeout=1200)
    tail = (res.stdout + res.stderr)[-6000:]
    assert res.returncode == 0, tail
    assert ' passed' in tail
