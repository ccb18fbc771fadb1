"""Shared helpers for the middleware and recorder tests (DDS on loopback only).

Every test module that may start a DDS participant calls :func:`require_loopback` at import
time.  It applies the project's loopback-only configuration (the same function the DDS backend
calls) and asserts it is in ``CYCLONEDDS_URI`` before any participant exists, and it removes a
user's ``PANTO_DDS_ALLOW_NETWORK`` so that neither this process nor its children can open DDS on
another interface.

Each test process also uses its own ``ROS_DOMAIN_ID`` (100..199, from the pid) so parallel test
runs and demos on the default domain 0 do not see each other.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from panto_ros.middleware import loopback

REPO = Path(__file__).resolve().parents[1]
DOMAIN_ID = 100 + os.getpid() % 100


def require_loopback() -> str:
    """Apply and assert the loopback-only DDS configuration; return it."""
    os.environ.pop(loopback.ALLOW_NETWORK_ENV, None)
    os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)
    os.environ['PANTO_BACKEND'] = 'dds'
    uri = loopback.apply_loopback_config()
    current = os.environ.get('CYCLONEDDS_URI')
    assert current == uri and loopback.is_loopback_config(current), \
        f'CYCLONEDDS_URI is not the loopback-only configuration: {current!r}'
    return current


def child_env(**extra: str) -> dict[str, str]:
    """Environment for a child process: loopback config, our domain, DDS backend, repo path."""
    env = dict(os.environ)
    env.pop(loopback.ALLOW_NETWORK_ENV, None)
    env['CYCLONEDDS_URI'] = loopback.loopback_config_xml()
    env['ROS_DOMAIN_ID'] = str(DOMAIN_ID)
    env['PANTO_BACKEND'] = 'dds'
    env['PYTHONPATH'] = str(REPO) + (os.pathsep + env['PYTHONPATH']
                                      if env.get('PYTHONPATH') else '')
    env['PYTHONUNBUFFERED'] = '1'
    env.update(extra)
    return env


def start_python(args: list[str], **popen: object) -> subprocess.Popen:
    """Start ``python args...`` with :func:`child_env`, stdout/stderr piped as text."""
    return subprocess.Popen([sys.executable, *args], env=child_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=str(REPO), **popen)


def wait_until(predicate: Callable[[], bool], timeout_s: float, step_s: float = 0.01) -> bool:
    """Poll ``predicate`` until true or the timeout (test code only; not for node code)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step_s)
    return bool(predicate())


def stop(process: subprocess.Popen, timeout_s: float = 5.0) -> tuple[str, str]:
    """Terminate a child if still running and return its (stdout, stderr)."""
    if process.poll() is None:
        process.terminate()
    try:
        out, err = process.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
    return out, err
