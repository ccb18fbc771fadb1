"""PANTO_CPUS / PANTO_RT_PRIORITY: a node process pins itself and its threads before the backend
starts (each case runs in a child process, so this test process keeps its own scheduling)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from panto_ros.middleware.base import parse_cpu_list

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# a child that applies the variables as create_node does, starts a thread, and reports both
CHILD = """
import json, os, threading
from panto_ros.middleware import base
base._apply_process_scheduling()
seen = {}
t = threading.Thread(target=lambda: seen.update(cpus=sorted(os.sched_getaffinity(0)),
                                                  policy=os.sched_getscheduler(0)))
t.start(); t.join()
print(json.dumps(dict(seen, fifo=os.SCHED_FIFO)))
"""


def _child(**env: str) -> subprocess.CompletedProcess:
    full = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    full.pop('PANTO_CPUS', None)
    full.pop('PANTO_RT_PRIORITY', None)
    full.update(env)
    return subprocess.run([sys.executable, '-c', CHILD], env=full, capture_output=True, text=True,
                          timeout=60)


@pytest.mark.parametrize('text, cpus', [('0', {0}), ('0,2', {0, 2}), ('0-3', {0, 1, 2, 3}),
                                        (' 1-2,5 ', {1, 2, 5})])
def test_cpu_list_parses_like_linux_cpulists(text: str, cpus: set[int]) -> None:
    assert parse_cpu_list(text) == cpus


@pytest.mark.parametrize('text', ['', 'a', '0-', '3-1', '0,,1', '-1'])
def test_malformed_cpu_list_is_refused(text: str) -> None:
    with pytest.raises(ValueError):
        parse_cpu_list(text)


@pytest.mark.skipif(not hasattr(os, 'sched_setaffinity'), reason='no sched_setaffinity')
def test_panto_cpus_pins_the_process_and_its_later_threads() -> None:
    cpu = min(os.sched_getaffinity(0))
    res = _child(PANTO_CPUS=str(cpu))
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)['cpus'] == [cpu]


def test_malformed_panto_cpus_is_an_error_naming_the_variable() -> None:
    res = _child(PANTO_CPUS='zero')
    assert res.returncode != 0 and 'PANTO_CPUS' in res.stderr


@pytest.mark.parametrize('value', ['100', 'high', '-3'])
def test_out_of_range_rt_priority_is_an_error_naming_the_variable(value: str) -> None:
    res = _child(PANTO_RT_PRIORITY=value)
    assert res.returncode != 0 and 'PANTO_RT_PRIORITY' in res.stderr


def test_rt_priority_applies_to_later_threads_or_warns_where_refused() -> None:
    res = _child(PANTO_RT_PRIORITY='1')
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out['policy'] == out['fifo'] or 'SCHED_FIFO not applied' in res.stderr
