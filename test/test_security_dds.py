"""DDS Security on the DDS backend (no ROS 2): the scenario of test_ros2_security.py with every
node -- the real damper_bridge_node, the simulator, the rogues -- on panto_ros's Cyclone DDS
backend, through the cyclonedds 0.10.2 binding built on Debian's security-enabled Cyclone DDS
(README "Security of a HIL setup"; ``.ci/run`` builds it in a scratch venv and runs this file
with it). Skipped with the reason where the installed binding cannot secure a participant (the
PyPI wheel: no security plugins; that refusal is test_security.py's).
"""
from __future__ import annotations

import os

import pytest

import _dds_helpers as helpers

helpers.require_loopback()
pytest.importorskip('cyclonedds')
pytest.importorskip('can')
pytest.importorskip('cryptography')

from panto_ros import security  # noqa: E402
from test_ros2_security import (hil_comparison, keystores, rogue_scenario,  # noqa: E402,F401
                                secured_env)

if os.environ.get('PANTO_REQUIRE_DDS_SECURITY') == '1' and not security.dds_binding_can_secure():
    raise RuntimeError('PANTO_REQUIRE_DDS_SECURITY=1 but the cyclonedds binding cannot secure')
pytestmark = [pytest.mark.dds, pytest.mark.skipif(
    not security.dds_binding_can_secure(),
    reason='the installed cyclonedds binding has no DDS Security (PyPI wheel >= 0.11); .ci/run '
           "runs this file with the 0.10.2 binding built on Debian's libddsc0debian")]


def test_secured_dds_bench_moves_only_on_its_simulator(tmp_path, secured_env) -> None:
    rogue_scenario(tmp_path, *secured_env, 'dds', lambda **extra: helpers.child_env(**extra))


@pytest.mark.slow
def test_secured_dds_hil_run_is_unaffected_by_rogues(tmp_path, keystores) -> None:
    hil_comparison(tmp_path, *keystores, lambda **extra: helpers.child_env(**extra))
