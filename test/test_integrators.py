"""Integrators: observed order of convergence, and ODE3 at 1 ms against solve_ivp."""
from __future__ import annotations

import math

import numpy as np
import pytest

from panto_ros.model.damper import LinearDamper
from panto_ros.model.params import load_params
from panto_ros.sim.integrators import METHODS, ORDER
from panto_ros.sim.reference import run_reference
from panto_ros.sim.runner import run
from panto_ros.sim.scenarios import build


@pytest.mark.parametrize('name', ['euler', 'ode3', 'rk4'])
def test_order_on_a_harmonic_oscillator(name):
    """y'' = -y from (1, 0): global error at t = 2 against cos/sin; order = log2 of the error ratio."""
    step = METHODS[name]

    def f(t, y):
        return (y[1], -y[0])

    errs = []
    for n in (100, 200, 400):
        h, y = 2.0 / n, (1.0, 0.0)
        for i in range(n):
            y = step(f, i * h, y, h)
        errs.append(math.hypot(y[0] - math.cos(2.0), y[1] + math.sin(2.0)))
    order = math.log2(errs[1] / errs[2])
    assert order == pytest.approx(ORDER[name], abs=0.15)


@pytest.fixture(scope='module')
def smooth_setup():
    """Holding the wire with a linear damper: smooth right-hand side, contact never lost."""
    p = load_params()
    st = build('operating', p, speed_kmh=0.0, duration=1.0)
    a, w, yh, vh = st.y0
    st.y0 = (a, w, yh + 0.003, vh + 0.05)        # a small push away from equilibrium
    return st


def _head_error(setup, damper, h, method, ref):
    r = run(setup, damper, h=h, method=method, coupling='internal')
    idx = np.rint(r['t'] / 1e-3).astype(int)
    return np.max(np.abs(r['y_h'] - ref['y'][2][idx]))


@pytest.mark.parametrize('method', ['ode3', 'rk4'])
def test_observed_order_on_the_pantograph(smooth_setup, method):
    damper = LinearDamper(9500.0)
    ref = run_reference(smooth_setup, damper, rtol=1e-12, atol=1e-14, exact=False)
    e1 = _head_error(smooth_setup, damper, 2e-3, method, ref)
    e2 = _head_error(smooth_setup, damper, 1e-3, method, ref)
    assert math.log2(e1 / e2) == pytest.approx(ORDER[method], abs=0.35)


def test_ode3_at_1ms_matches_reference_on_operating_scenario():
    """Stated error: monolithic ODE3 at 1 ms within 1e-3 N of solve_ivp (DOP853, rtol 1e-11) in
    contact force over 3 s at 200 km/h; the co-simulation (inputs held per 1 ms step) within 0.5 N."""
    p = load_params(case=2)
    st = build('operating', p, duration=3.0)
    ref = run_reference(st, rtol=1e-11, atol=1e-13)
    mono = run(st, coupling='internal')
    sampled = run(st, coupling='sampled')
    n = len(mono['t'])
    assert np.max(np.abs(mono['F_c'] - ref['F_c'][:n])) < 1e-3
    assert np.max(np.abs(sampled['F_c'] - ref['F_c'][:n])) < 0.5
