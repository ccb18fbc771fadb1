"""The calibrated parameter set holds 1.719 m at 70 +- 5 N and lowers E to rest at 0.170 m."""
from __future__ import annotations

import numpy as np
import pytest

from panto_ros.model.params import load_params
from panto_ros.sim.runner import run
from panto_ros.sim.scenarios import build


@pytest.mark.parametrize('case', [1, 2, 3])
def test_holds_collector_at_1719_with_70N_static_contact_force(case):
    st = build('operating', load_params(case=case), speed_kmh=0.0, duration=2.0)
    r = run(st)
    assert np.max(np.abs(r['y_h'] - 1.719)) < 1e-6
    assert np.all(np.abs(r['F_c'] - 70.0) < 5.0)


@pytest.mark.parametrize('case', [1, 2, 3])
def test_lowering_ends_with_joint_e_at_rest_at_017(case):
    r = run(build('lowering', load_params(case=case)))
    assert r['y_e'][-1] == pytest.approx(0.170, abs=0.003)
    assert abs(r['y_e_dot'][-1]) < 5e-3              # at rest: a few mm/s of residual ringing
    assert np.all(r['x'] <= load_params().damper.s_a / 2)       # never beyond full extension


@pytest.mark.parametrize('case', [1, 2, 3])
def test_raising_reaches_stable_contact_at_operating_height(case):
    r = run(build('raising', load_params(case=case), duration=8.0))
    assert r['y_h'][0] == pytest.approx(0.27, abs=1e-3)
    assert r['y_h'][-1] == pytest.approx(1.719, abs=2e-3)
    assert r['F_c'][-1] == pytest.approx(70.0, abs=5.0)
