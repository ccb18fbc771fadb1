"""The optional compiled batch path (sim/compiled.py, numba) against the scalar CoupledStepper
run case by case (both couplings) and against the numpy batch path; skipped cleanly without
numba."""
from __future__ import annotations

import numpy as np
import pytest

from panto_ros.model.params import load_params
from panto_ros.sim import compiled
from panto_ros.sim.batch import run_batch
from panto_ros.sim.runner import run
from panto_ros.sim.scenarios import build

pytest.importorskip('numba')

TOL = 1e-9
DURATION = {'operating': 1.0, 'raising': 1.5, 'lowering': 2.5}


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    scale = max(float(np.max(np.abs(b))), 1e-300)
    return float(np.max(np.abs(a - b))) / scale


def _setups(scenario: str, overrides: dict | None = None):
    """Mixed cases: damper case, C0, F_const, b-c-d level and speed differ."""
    base = load_params()
    if overrides:
        base = base.replace(**overrides)
    out = []
    for case, c0, fc, lvl, v in ((1, 15570.0, 927.7, 3.2, 250.0), (2, 9000.0, 480.0, 1.0, 200.0),
                                 (3, 4000.0, 31.0, 0.32, 120.0)):
        p = base.replace(**{'damper.case': case, f'damper.cases.{case}.C0': c0,
                            f'damper.cases.{case}.F_const': fc, f'damper.cases.{case}.bcd_level': lvl})
        out.append(build(scenario, p, speed_kmh=v if scenario == 'operating' else None,
                         duration=DURATION[scenario]))
    return out


@pytest.mark.parametrize('damper', ['simplified', 'full', 'linear'])
@pytest.mark.parametrize('scenario', sorted(DURATION))
def test_compiled_batch_equals_scalar_and_numpy_runs(scenario, damper):
    setups = _setups(scenario)
    c = run_batch(setups, [damper] * len(setups), compiled=True)
    assert c.path == 'compiled'
    n = run_batch(setups, [damper] * len(setups), compiled=False)
    assert n.path == 'numpy'
    worst_s = worst_n = 0.0
    for j, st in enumerate(setups):
        r = run(st, damper, coupling='sampled')
        s = c.series(j)
        for k in r.series:
            worst_s = max(worst_s, _rel(s[k], r[k]))
            worst_n = max(worst_n, _rel(s[k], n.series(j)[k]))
    assert worst_s <= TOL and worst_n <= TOL, (worst_s, worst_n)
    if scenario == 'lowering':          # through the shielding zone and onto the base stop
        p = setups[0].params.damper
        assert c.field('x').max() > p.s_a / 2.0 - p.s1 + p.ds1
        assert (c.field('y_e') < setups[0].params.base_stop.y_stop).any()


@pytest.mark.parametrize('damper', ['simplified', 'full', 'linear'])
@pytest.mark.parametrize('scenario', ['raising', 'lowering'])
def test_compiled_internal_coupling_equals_the_scalar_internal_run(scenario, damper):
    """coupling='internal' (law and k_c at every stage, sub-steps near the base stop) against
    the scalar runner with the same coupling."""
    setups = _setups(scenario)
    c = run_batch(setups, [damper] * len(setups), coupling='auto', compiled=True)
    assert c.path == 'compiled' and c.coupling == 'internal'
    worst = 0.0
    for j, st in enumerate(setups):
        r = run(st, damper, coupling='internal')
        s = c.series(j)
        for k in r.series:
            worst = max(worst, _rel(s[k], r[k]))
    assert worst <= TOL, worst
    if scenario == 'lowering':           # the sub-steps near the base stop were exercised
        assert (c.field('y_e') < setups[0].params.base_stop.y_stop).any()


@pytest.mark.parametrize('over', [{'damper.covering': 'step'}, {'damper.compression_law': 'min'},
                                  {'damper.compression_law': 'tanh_c0'}, {'damper.full_ab': 'fit'}])
def test_compiled_laws_of_every_covering_and_compression_law(over):
    """Each orifice covering and compression law of damper.py, through the zone (lowering)."""
    setups = _setups('lowering', over)
    for damper in ('simplified', 'full'):
        c = run_batch(setups, [damper] * 3, compiled=True)
        assert c.path == 'compiled'
        for j, st in enumerate(setups):
            r = run(st, damper, coupling='sampled')
            for k in ('F_d', 'x', 'y_e_ddot', 'F_c'):
                assert _rel(c.field(k)[:, j], r[k]) <= TOL, (damper, k)


def test_what_the_kernel_does_not_cover_falls_back_to_numpy():
    """A wire-height disturbance (pulse scenario), a switched-off path, a model without an array
    law: the numpy path runs, with the scalar run's numbers."""
    p = load_params(case=2)
    pulse = build('displacement_pulse', p, duration=0.5)
    assert run_batch([pulse], compiled=True).path == 'numpy'
    op = build('operating', p, duration=0.2)
    compiled.set_enabled(False)
    try:
        assert run_batch([op]).path == 'numpy'
    finally:
        compiled.set_enabled(True)
    assert run_batch([op]).path == 'compiled'


def test_a_state_leaving_the_table_falls_back_with_the_same_numbers():
    """Started below the table's lowest angle, the kernel gives up and the numpy path (exact
    kinematics outside the table) runs: equal to the scalar run."""
    p = load_params(case=2)
    st = build('lowering', p, duration=0.3)
    tab = st.model._table
    st.y0 = (tab.a0 - 0.002,) + tuple(st.y0[1:])
    b = run_batch([st], compiled=True)
    assert b.path == 'numpy'
    r = run(st, coupling='sampled')
    assert _rel(b.field('alpha')[:, 0], r['alpha']) <= TOL
