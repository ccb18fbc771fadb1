"""Kinematics (Eqs. 1-4, 9, 10, 17-20): loop closure and analytic derivatives."""
from __future__ import annotations

import math

import numpy as np
import pytest

from panto_ros.model.kinematics import Kinematics, KinematicsTable
from panto_ros.model.params import load_params


@pytest.fixture(scope='module')
def kin():
    return Kinematics(load_params())


def _alphas(kin, n=60):
    g = kin.params.geometry
    return np.linspace(g.alpha_min, g.alpha_max, n)


def test_loop_closes_to_1e_9_m_over_the_working_range(kin):
    l1, l2 = kin.l1, kin.l2
    for a in _alphas(kin):
        st = kin.eval(a)
        # both routes to D: A + l1 e(theta2) and C + l2 e(theta1)
        ax, ay = kin.l0, -kin.h0
        cx, cy = kin.l3 * math.cos(a), kin.l3 * math.sin(a)
        d1 = (ax + l1 * math.cos(st.theta2), ay + l1 * math.sin(st.theta2))
        d2 = (cx + l2 * math.cos(st.theta1), cy + l2 * math.sin(st.theta1))
        assert math.hypot(d1[0] - d2[0], d1[1] - d2[1]) < 1e-9


def test_physical_branch_is_the_printed_root_of_eq1(kin):
    for a in _alphas(kin, 20):
        assert kin.theta2_eq1(a, +1.0) == pytest.approx(kin.eval(a).theta2, abs=1e-9)
        assert abs(kin.theta2_eq1(a, -1.0) - kin.eval(a).theta2) > 1e-3


def test_joint_e_moves_on_a_near_vertical_line_between_the_papers_heights(kin):
    xs = [kin.eval(a).x_e for a in _alphas(kin)]
    assert max(xs) - min(xs) < 0.01
    assert kin.eval(kin.alpha_of_ye(0.17)).y_e == pytest.approx(0.17, abs=1e-12)
    assert math.degrees(kin.alpha_of_ye(1.629)) == pytest.approx(28.6, abs=0.1)


def _fd(f, a, h=1e-6):
    return (f(a + h) - f(a - h)) / (2 * h)


@pytest.mark.parametrize('name, of', [
    ('k4', 'y_e'), ('k5', 's'), ('k6', 'theta2'), ('k7', 'theta1'), ('k8', 'k6'), ('k9', 'k7'),
    ('dk5', 'k5'),
])
def test_derivative_matches_central_difference(kin, name, of):
    for a in _alphas(kin, 25):
        analytic = getattr(kin.eval(a), name)
        numeric = _fd(lambda x: getattr(kin.eval(x), of), a)
        assert analytic == pytest.approx(numeric, rel=1e-6, abs=1e-9), (name, a)


def test_k10_is_minus_the_derivative_of_k4(kin):
    for a in _alphas(kin, 25):
        assert kin.eval(a).k10 == pytest.approx(-_fd(lambda x: kin.eval(x).k4, a), rel=1e-6)


def test_damper_shortens_as_the_frame_rises(kin):
    # lowering extends the damper, raising compresses it (parameters.md section 1)
    assert all(kin.eval(a).k5 < 0 for a in _alphas(kin))


def test_eq19_converts_alpha_rates_to_joint_e_rates(kin):
    a, w, acc = math.radians(20.0), 0.3, -0.7
    st = kin.eval(a)
    ye_dot = st.k4 * w
    ye_ddot = st.k4 * acc - st.k10 * w * w
    # Eq. 19 inverted: alpha_ddot = ye_ddot / k4 + k10 ye_dot^2 / k4^3 ... as printed uses k4^2
    alpha_ddot = ye_ddot / st.k4 + st.k10 * ye_dot ** 2 / st.k4 ** 3
    assert alpha_ddot == pytest.approx(acc, rel=1e-12)


def test_table_interpolates_exact_kinematics_to_1e_8_of_each_range(kin):
    tab = KinematicsTable(kin)
    rng = np.random.default_rng(0)
    g = kin.params.geometry

    def exact(a):
        st = kin.eval(a)
        return np.array([st.y_e, st.k4, st.s, st.k5, st.J_f, st.U_f, st.G_f])

    scale = np.max(np.abs([exact(a) for a in _alphas(kin, 200)]), axis=0)
    for a in rng.uniform(g.alpha_min, g.alpha_max, 300):
        err = np.abs(np.array(tab.lookup(a)) - exact(a)) / scale
        assert np.all(err < 1e-8), err


def test_table_cells_converted_on_first_use_hold_the_node_values_at_block_edges(kin):
    """The scalar rows are made a block at a time on first use (issue 16): the first and last
    cell of a block, and the table's last cell, must start at the exact kinematics of their node
    and end at the next node's."""
    from panto_ros.model.kinematics import CELL_BLOCK
    tab = KinematicsTable(kin)
    assert all(c is None for c in tab.cells[:3])           # nothing converted before use
    for i in (0, CELL_BLOCK - 1, CELL_BLOCK, 3 * CELL_BLOCK + 7, tab.n - 2):
        row = tab.cell(i)
        for node, r in ((i, 0.0), (i + 1, 1.0)):
            st = kin.eval(tab.a0 + node * tab.da)
            want = [st.y_e, st.k4, st.s, st.k5, st.J_f, st.U_f, st.G_f, -st.k10]
            got = [row[2 * q] + r * row[2 * q + 1] for q in range(8)]
            assert got == pytest.approx(want, rel=1e-9, abs=1e-12), (i, node)
    assert tab.cells[CELL_BLOCK + 1] is not None and tab.cells[2 * CELL_BLOCK] is None
