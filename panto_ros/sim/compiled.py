"""Optional compiled path of the batch stepper: a whole batch run in one numba call.

:func:`panto_ros.sim.batch.run_batch` steps N cases as numpy arrays, one numpy call per
operation over all cases: about 150 calls a step whatever N is, so on a loaded 2-core host
(1.5-2 us a call) a step of 128 cases costs ~0.5 ms, ~4 us per case-step.  The interpreter,
not the arithmetic, is the cost.  Here the same run -- the coupled step of
:class:`~panto_ros.sim.stepper.CoupledStepper` (ODE3, inputs held over a step), the kinematics
table look-up of :meth:`~panto_ros.model.pantograph.Pantograph._make_rhs`, the scalar damper
laws of :mod:`panto_ros.model.damper` (:func:`~panto_ros.model.damper.simplified_scalar`,
:func:`~panto_ros.model.damper.full_scalar`, ``linear``) and Eq. 23 per case's speed
(:meth:`~panto_ros.model.catenary.Catenary.k_c_function`) -- is one compiled loop over cases
and steps, written in the scalar code's order of operations (so a case equals its scalar run
to the last bit where LLVM's and libm's cos/tanh/pow agree; ``test_batch`` checks <= 1e-9).

Used only when numba imports (``pip install panto_ros[fast]``; Debian 12 / Ubuntu 24.04:
``python3-numba``) and only for what it covers: the three base damper models through
:func:`panto_ros.sim.batch.array_law`'s condition, no external force or wire-height
disturbance, every angle inside the kinematics table; both couplings (``sampled``, and
``internal`` with the sub-steps near the base stop of :func:`panto_ros.sim.runner.run`).
Anything else -- and a run whose state leaves the table or becomes non-finite -- is the numpy
path's (:func:`run` returns False), which gives the same numbers and the same errors.
``PANTO_NO_JIT=1`` (or :func:`set_enabled`) disables it.  The first call in a process compiles
(a few seconds) or loads
the cached machine code (``cache=True``: ``__pycache__`` or numba's user cache folder).
"""
from __future__ import annotations

import math
import os
from typing import Any, Sequence

import numpy as np

try:                                            # optional: the numpy path is the fallback
    import numba
except ImportError:                             # pragma: no cover - depends on the install
    numba = None

AVAILABLE = numba is not None
"""True if numba imports."""
_enabled = os.environ.get('PANTO_NO_JIT', '') in ('', '0')


def enabled() -> bool:
    """True if :func:`run` may run: numba imports and neither ``PANTO_NO_JIT=1`` nor
    :func:`set_enabled` turned it off."""
    return AVAILABLE and _enabled


def set_enabled(on: bool) -> None:
    """Turn the compiled path on or off in this process (and the workers it forks later)."""
    global _enabled
    _enabled = bool(on)

LAW_LINEAR, LAW_SIMPLIFIED, LAW_FULL = 0, 1, 2
CMP_TANH, CMP_MIN, CMP_CONSTANT = 0, 1, 2
# rows of the per-case parameter array P (N columns)
(_S0, _KH, _CH, _LH, _MH, _YC, _FAERO, _WH, _FUP, _YSTOP, _KSTOP, _CSTOP, _MFRIC, _WFRIC,
 _LV0, _LV1, _TSW, _TDEAD, _TAU, _L0, _L1, _L2, _L3, _X0, _V, _K0, _KC, _KD, _KCC, _WC,
 _WD) = range(31)
N_PARAMS = 31


def _kernel(R, a0, inv_da, n_last, h, t0, n, Y0, P, kind, ot, bounds, hist, acc, FD, KC,
            internal, m_sub):
    """Run every case (column of Y0, P) n steps; return -1, or the first case that left the
    table or became non-finite (the caller then uses the numpy path).

    R is the table as (n - 1, 16) rows, columns 0-7 the values at a cell's start (y_e, k4, s,
    k5, J_f, U_f, G_f, dk4/dalpha), 8-15 their increments over the cell
    (:meth:`~panto_ros.model.kinematics.KinematicsTable.arrays` transposed).  ``internal``:
    the internal coupling of :func:`panto_ros.sim.runner.run` (damper law and k_c at every
    stage), with ``m_sub`` sub-steps of h/m_sub in a step that starts with E near the base
    stop (the criterion on the previous step's start state).  One function without calls, so
    that numba compiles it fast and keeps every value in registers."""
    N = Y0.shape[1]
    A_0, a_1, k11, A_f, d1, circular, cmp_law = ot[0], ot[1], ot[2], ot[3], ot[4], ot[5] > 0.5, int(ot[6])
    x_ab = bounds[0] - (0.5 * d1 if circular else 0.0)
    pi = math.pi
    for j in range(N):
        s0, k_h, c_h, l_h, m_h = P[_S0, j], P[_KH, j], P[_CH, j], P[_LH, j], P[_MH, j]
        y_c0, F_aero, W_h, F_up = P[_YC, j], P[_FAERO, j], P[_WH, j], P[_FUP, j]
        y_stop, k_stop, c_stop = P[_YSTOP, j], P[_KSTOP, j], P[_CSTOP, j]
        M_fric, w_fric = P[_MFRIC, j], P[_WFRIC, j]
        lv0, lv1, t_sw, t_dead, tau = P[_LV0, j], P[_LV1, j], P[_TSW, j], P[_TDEAD, j], P[_TAU, j]
        constant_level = lv0 == lv1
        L0, L1, L2, L3 = P[_L0, j], P[_L1, j], P[_L2, j], P[_L3, j]
        cx0, cv, K0, Kc, Kd, Kcc, wc, wd = (P[_X0, j], P[_V, j], P[_K0, j], P[_KC, j], P[_KD, j],
                                            P[_KCC, j], P[_WC, j], P[_WD, j])
        y0, y1, y2, y3 = Y0[0, j], Y0[1, j], Y0[2, j], Y0[3, j]
        hist[0, 0, j], hist[0, 1, j], hist[0, 2, j], hist[0, 3, j] = y0, y1, y2, y3
        near = False
        ye_start = ve_start = 0.0
        for i in range(n):
            t = t0 + i * h
            n_sub = m_sub if (internal and near) else 1
            hs = h / n_sub                      # h itself without sub-steps
            hh = 0.5 * hs
            h3 = 0.75 * hs
            F_d = k_c = 0.0
            for sub in range(n_sub):
                tk = t + sub * hs
                k10 = k11_ = k12 = k13_ = 0.0
                k20 = k21 = k22 = k23 = 0.0
                k30 = k31 = k32 = k33 = 0.0
                for stage in range(3):
                    if stage == 0:
                        ts, a_, w_, yh, vh = tk, y0, y1, y2, y3
                    elif stage == 1:
                        ts = tk + hh
                        a_, w_, yh, vh = y0 + hh * k10, y1 + hh * k11_, y2 + hh * k12, y3 + hh * k13_
                    else:
                        ts = tk + h3
                        a_, w_, yh, vh = y0 + h3 * k20, y1 + h3 * k21, y2 + h3 * k22, y3 + h3 * k23
                    # table look-up (Pantograph._make_rhs); outside: the numpy path's
                    u = (a_ - a0) * inv_da
                    if not (u >= 0.0):
                        return j
                    c = int(u)
                    if c >= n_last:
                        return j
                    r = u - c
                    y_e = R[c, 0] + r * R[c, 8]
                    k4 = R[c, 1] + r * R[c, 9]
                    k5 = R[c, 3] + r * R[c, 11]
                    if stage == 0 or internal:
                        # damper force at the stage's state (Eqs. 10, 43; damper.py's scalar laws)
                        x = R[c, 2] + r * R[c, 10] - s0
                        xd = k5 * w_
                        if kind == LAW_LINEAR:
                            F_d = L0 * xd
                        elif xd >= 0.0:
                            if x < x_ab:
                                F_d = L0 * xd if kind == LAW_SIMPLIFIED else L0 * xd * xd
                            else:
                                covered = 0.0
                                w = 0.0
                                for m in range(6):
                                    b = bounds[m]
                                    if circular:
                                        uu = x - b + 0.5 * d1
                                        if uu <= 0.0:
                                            break
                                        if uu >= d1:
                                            f = 1.0
                                        else:
                                            cz = 1.0 - 2.0 * uu / d1
                                            f = (math.acos(cz) - cz * math.sqrt(max(1.0 - cz * cz, 0.0))) / pi
                                    else:
                                        if x < b:
                                            break
                                        f = 1.0
                                    covered += f
                                    if m == 0:
                                        w = f
                                A = A_0 + a_1 * (6.0 - covered)
                                Ku = k11 * (1.0 + A_f * A_f / (A * A))
                                if kind == LAW_SIMPLIFIED:       # L0 C0, L2 bcd_level
                                    K = w * L2 * Ku
                                    F_d = (1.0 - w) * L0 * xd + K * xd * xd
                                else:                            # L0 K_ab, L2 bcd_level
                                    aa = (1.0 - w) * L0 + w * L2 * Ku
                                    F_d = aa * xd * xd
                        else:
                            uc = -xd
                            if kind == LAW_SIMPLIFIED:           # L1 F_const, L3 v_t
                                if cmp_law == CMP_TANH:
                                    F_d = -L1 * math.tanh(uc / L3)
                                elif cmp_law == CMP_MIN:
                                    F_d = -L1 * uc / L3 if uc < L3 else -L1
                                else:
                                    F_d = -L1
                            else:                                # L1 k13 (Eq. 39)
                                F_d = -L1 * uc ** (2.0 / 3.0)
                        # catenary stiffness (Eq. 23, Catenary.k_c_function)
                        cxx = cx0 + cv * ts
                        cc = math.cos(wc * cxx)
                        k_c = K0 + (Kc + Kcc * cc) * cc + Kd * math.cos(wd * cxx)
                        if stage == 0 and sub == 0:              # the step's held inputs
                            FD[i, j] = F_d
                            KC[i, j] = k_c
                            ye_start, ve_start = y_e, k4 * w_
                    J = R[c, 4] + r * R[c, 12]
                    U_f = R[c, 5] + r * R[c, 13]
                    G_f = R[c, 6] + r * R[c, 14]
                    v_e = k4 * w_
                    F_s = k_h * (yh - y_e - l_h) + c_h * (vh - v_e)
                    pen = yh - y_c0
                    F_head = -F_s - W_h + F_aero
                    if pen > 0.0:
                        F_head -= k_c * pen
                    if constant_level:
                        lam = lv0
                    else:
                        te = ts - t_sw - t_dead
                        if te < 0.0:
                            lam = lv0
                        elif tau <= 0.0:
                            lam = lv1
                        else:
                            lam = lv1 + (lv0 - lv1) * math.exp(-te / tau)
                    Q = lam * (G_f + k4 * F_up) - G_f + k4 * F_s - k5 * F_d
                    d = y_stop - y_e
                    if d > 0.0:
                        F_st = k_stop * d - c_stop * v_e
                        if F_st > 0.0:
                            Q += k4 * F_st
                    if M_fric > 0.0:
                        Q -= M_fric * math.tanh(w_ / w_fric)
                    d1_ = (Q - U_f * w_ * w_) / J
                    d3_ = F_head / m_h
                    if stage == 0:
                        k10, k11_, k12, k13_ = w_, d1_, vh, d3_
                    elif stage == 1:
                        k20, k21, k22, k23 = w_, d1_, vh, d3_
                    else:
                        k30, k31, k32, k33 = w_, d1_, vh, d3_
                if sub == 0:
                    acc[i, 0, j] = k11_
                    acc[i, 1, j] = k13_
                h9 = hs / 9.0
                y0 = y0 + h9 * (2.0 * k10 + 3.0 * k20 + 4.0 * k30)
                y1 = y1 + h9 * (2.0 * k11_ + 3.0 * k21 + 4.0 * k31)
                y2 = y2 + h9 * (2.0 * k12 + 3.0 * k22 + 4.0 * k32)
                y3 = y3 + h9 * (2.0 * k13_ + 3.0 * k23 + 4.0 * k33)
                chk = y0 + y1 + y2 + y3
                if chk - chk != 0.0:
                    return j
            if internal and m_sub > 1:      # E within 0.1 mm plus three steps of travel of the stop
                near = abs(ye_start - y_stop) < 1e-4 + 3.0 * h * abs(ve_start)
            hist[i + 1, 0, j], hist[i + 1, 1, j], hist[i + 1, 2, j], hist[i + 1, 3, j] = y0, y1, y2, y3
    return -1


_compiled: Any = None


def _get_kernel() -> Any:
    global _compiled
    if _compiled is None:
        _compiled = numba.njit(cache=True, nogil=True)(_kernel)
    return _compiled


def warm() -> bool:
    """Compile, or load from the cache, the kernel in this process (before a pool forks its
    workers, so each does not load it again); True if it is available."""
    if not enabled():
        return False
    z2, z3 = np.zeros((4, 0)), np.zeros((1, 4, 0))
    _get_kernel()(np.zeros((1, 16)), 0.0, 1.0, 1, 1e-3, 0.0, 0, z2, np.zeros((N_PARAMS, 0)), LAW_LINEAR,
                  np.zeros(7), np.zeros(6), z3, np.zeros((0, 2, 0)), np.zeros((0, 0)), np.zeros((0, 0)),
                  False, 1)
    return True


def covers(setups: Sequence[Any], dampers: Sequence[Any]) -> bool:
    """True if :func:`run` covers these set-ups and damper models (it may still fall back
    if a state leaves the kinematics table)."""
    return (law_spec(dampers) is not None
            and all(st.model.F_ext is None and st.model.dy_c is None for st in setups))


def law_spec(models: Sequence[Any]) -> tuple[int, np.ndarray, np.ndarray, np.ndarray] | None:
    """(kind, L (4, N) per-case law constants, orifice constants, stage bounds) of N base damper
    models, or None if the kernel does not cover them (the condition of
    :func:`panto_ros.sim.batch.array_law`: one exact class, one orifice table)."""
    from panto_ros.model.damper import FullDamper, LinearDamper, SimplifiedDamper
    models = list(models)
    cls = type(models[0]) if models else None
    if cls not in (LinearDamper, SimplifiedDamper, FullDamper) or any(type(m) is not cls for m in models):
        return None
    N = len(models)
    L = np.zeros((4, N))
    if cls is LinearDamper:
        L[0] = [m.C_lin for m in models]
        return LAW_LINEAR, L, np.zeros(7), np.zeros(6)
    tab = models[0].table
    if any(m.table != tab for m in models) or len(tab.bounds) != 6:
        return None
    if tab.covering not in ('circular', 'step'):
        return None
    ot = np.array([tab.A_0, tab.a_1, tab.k11, tab.A_f, tab.d1, 1.0 if tab.covering == 'circular' else 0.0,
                   0.0])
    if cls is SimplifiedDamper:
        law = models[0].law
        if law in ('tanh', 'tanh_c0'):
            ot[6] = CMP_TANH
        elif law == 'min':
            ot[6] = CMP_MIN
        else:
            ot[6] = CMP_CONSTANT
        L[0] = [m.C0 for m in models]
        L[1] = [m.F_const for m in models]
        L[2] = [m.bcd_level for m in models]
        L[3] = [m.v_sat for m in models]
        return LAW_SIMPLIFIED, L, ot, np.array(tab.bounds, dtype=float)
    L[0] = [m.K_ab for m in models]
    L[1] = [m.k13 for m in models]
    L[2] = [m.bcd_level for m in models]
    return LAW_FULL, L, ot, np.array(tab.bounds, dtype=float)


def run(stepper: Any, setups: Sequence[Any], models: Sequence[Any], F_d: np.ndarray,
        k_c: np.ndarray, internal: bool = False, substeps: int = 1) -> bool:
    """Run the whole batch of ``stepper`` (a fresh :class:`~panto_ros.sim.batch.BatchStepper`
    with history) in one compiled call, filling its history, F_d and k_c (n, N): ``sampled``
    coupling, or with ``internal`` the internal one with ``substeps`` sub-steps near the base
    stop (as :func:`panto_ros.sim.runner.run`).  True if done, False if the compiled path does
    not cover the batch or the run left the table or became non-finite (nothing is then
    changed that the numpy path needs)."""
    if not enabled() or stepper.hist is None or stepper.n != 0:
        return False
    spec = law_spec(models)
    if spec is None:
        return False
    M = stepper.models
    if not covers(setups, models):
        return False
    kind, L, ot, bounds = spec
    N, n = stepper.N, F_d.shape[0]
    P = np.empty((N_PARAMS, N))
    for j, (m, st) in enumerate(zip(M, setups)):
        cat, cmd = st.catenary, m.command
        K0, Kc, Kd, Kcc = cat._K
        P[:, j] = (m.params.damper.s0, m.k_h, m.c_h, m.l_h, m.m_h, m.y_c, m.F_aero, m.W_h,
                   m.F_u + m.W_h, m.y_stop, m.k_stop, m.c_stop, m.M_fric, m.w_fric, cmd.level0,
                   cmd.level1, cmd.t_switch, m.dead_time, m.tau, L[0, j], L[1, j], L[2, j],
                   L[3, j], cat.x0, cat.v, K0, Kc, Kd, Kcc, cat._wc, cat._wd)
    if any(m.M_fric > 0.0 and not m.w_fric > 0.0 for m in M):
        return False
    tab = stepper.table
    bad = _get_kernel()(stepper._R, float(tab.a0), float(tab.inv_da), int(tab.n - 1), stepper.h, stepper.t0,
                        n, np.ascontiguousarray(stepper.hist[0]), P, kind, ot, bounds, stepper.hist,
                        stepper.acc, F_d, k_c, bool(internal), int(substeps))
    if bad >= 0:
        return False
    stepper.n = n
    stepper.y = stepper.hist[n]
    return True
