"""Framework dynamics (Eqs. 5-16) against energy conservation and a numerical Lagrangian."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from panto_ros.model.kinematics import Kinematics
from panto_ros.model.params import G, load_params
from panto_ros.sim.scenarios import build


@pytest.fixture(scope='module')
def params():
    return load_params()


@pytest.fixture(scope='module')
def kin(params):
    return Kinematics(params)


def _bodies(kin, a):
    """Centre-of-mass positions and body angles of the three links at alpha (independent of J_f)."""
    m = kin.m
    st = kin.eval(a)
    ax, ay = kin.l0, -kin.h0
    p1 = (ax + m.l_m1 * math.cos(st.theta2), ay + m.l_m1 * math.sin(st.theta2))
    p3 = (m.l_m3 * math.cos(a), m.l_m3 * math.sin(a))
    phi = st.theta1 - kin.beta
    p4 = (kin.l3 * math.cos(a) + m.l_m4 * math.cos(phi), kin.l3 * math.sin(a) + m.l_m4 * math.sin(phi))
    return (p1, st.theta2), (p3, a), (p4, st.theta1)


def _T_numeric(kin, a, w, h=1e-5):
    """Kinetic energy from finite-difference velocities of the bodies."""
    m = kin.m
    masses = (m.m1, m.m3, m.m4)
    J_com = (m.J1 - m.m1 * m.l_m1 ** 2, m.J3 - m.m3 * m.l_m3 ** 2, m.J4)
    plus, minus = _bodies(kin, a + h), _bodies(kin, a - h)
    T = 0.0
    for mass, J, (pp, tp), (pm, tm) in zip(masses, J_com, plus, minus):
        vx, vy = (pp[0] - pm[0]) / (2 * h) * w, (pp[1] - pm[1]) / (2 * h) * w
        om = (tp - tm) / (2 * h) * w
        T += 0.5 * mass * (vx * vx + vy * vy) + 0.5 * J * om * om
    return T


def test_effective_inertia_equals_numerical_lagrangian(kin):
    for a in np.linspace(kin.params.geometry.alpha_min, kin.params.geometry.alpha_max, 15):
        J_num = 2.0 * _T_numeric(kin, a, 1.0)
        assert kin.eval(a).J_f == pytest.approx(J_num, rel=1e-6)


def test_coefficient_U_f_is_half_the_slope_of_the_numerical_inertia(kin):
    h = 1e-3   # outer difference of an inner difference: larger step against round-off
    for a in np.linspace(kin.params.geometry.alpha_min + 0.01, kin.params.geometry.alpha_max - 0.01, 12):
        J = [2 * _T_numeric(kin, a + k * h, 1.0) for k in (-2, -1, 1, 2)]
        dJ = (J[0] - 8 * J[1] + 8 * J[2] - J[3]) / (12 * h)      # fourth-order stencil
        assert kin.eval(a).U_f == pytest.approx(0.5 * dJ, rel=1e-5, abs=1e-6)


def test_gravity_moment_is_the_slope_of_the_potential(kin):
    h = 1e-6
    for a in np.linspace(kin.params.geometry.alpha_min, kin.params.geometry.alpha_max, 12):
        dU = (kin.potential(a + h) - kin.potential(a - h)) / (2 * h)
        assert kin.eval(a).G_f == pytest.approx(dU, rel=1e-7)


def test_framework_alone_conserves_energy_with_an_elastic_stop(params, kin):
    """Actuator, damper and head removed; the base stop made elastic (c = 0): T + U is constant."""
    k_stop, y_stop = params.base_stop.k_stop, params.base_stop.y_stop

    def stop_energy(y_e):
        d = y_stop - y_e
        return 0.5 * k_stop * d * d if d > 0 else 0.0

    def f(t, y):
        st = kin.eval(y[0])
        d = y_stop - st.y_e
        Q = -st.G_f + (st.k4 * k_stop * d if d > 0 else 0.0)
        return [y[1], (Q - st.U_f * y[1] ** 2) / st.J_f]

    def energy(y):
        st = kin.eval(y[0])
        return 0.5 * st.J_f * y[1] ** 2 + kin.potential(y[0]) + stop_energy(st.y_e)

    y0 = [kin.alpha_of_ye(1.0), 0.8]            # thrown upwards from 1 m, falls onto the stop
    sol = solve_ivp(f, (0.0, 5.0), y0, method='DOP853', rtol=1e-12, atol=1e-12, max_step=2e-3,
                    dense_output=False, t_eval=np.linspace(0, 5, 501))
    assert sol.success
    e = np.array([energy(sol.y[:, i]) for i in range(sol.y.shape[1])])
    assert np.min(sol.y[0]) < kin.alpha_of_ye(y_stop)   # it did hit the stop
    assert np.max(np.abs(e - e[0])) / abs(e[0]) < 1e-6


def test_equilibrium_in_contact_has_contact_force_equal_to_uplift(params):
    setup = build('operating', params, speed_kmh=0.0, table=False)
    m, y0 = setup.model, setup.y0
    k_c = setup.catenary.k_c(0.0)
    dy = m.rhs(0.0, y0, 0.0, k_c)
    assert max(abs(v) for v in dy) < 1e-9
    assert m.contact_force(0.0, y0[2], k_c) == pytest.approx(params.actuator.F_u, rel=1e-9)
    assert y0[2] == pytest.approx(1.719, abs=1e-12)
    assert m.kin.eval(y0[0]).y_e == pytest.approx(1.629, abs=2e-4)


def test_head_weight_acts_on_the_head_not_against_the_frame(params):
    """Sign check of Eqs. 8/15/21: with no uplift and no contact the head falls at g."""
    setup = build('lowering', params, table=False)
    m = setup.model
    y = (setup.y0[0], 0.0, setup.y0[2] - 0.5, 0.0)     # head far below the wire
    alpha = y[0]
    y_e = m.kin.eval(alpha).y_e
    y = (alpha, 0.0, y_e + m.l_h, 0.0)                  # suspension at free length
    dy = m.rhs(0.0, y, 0.0, 0.0)
    assert dy[3] == pytest.approx(-G, rel=1e-12)
