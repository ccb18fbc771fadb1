"""The coupled step for many cases at once: sweeps and optimisation as numpy arrays.

:class:`BatchStepper` advances N cases of the pantograph (:mod:`panto_ros.model.pantograph`,
Eqs. 5-22) together: the state is a (4, N) array (alpha, alpha_dot, y_h, y_h_dot), every
parameter that may differ between cases (head, actuator, base stop, wire height, speed through
the catenary and the aerodynamic uplift, damper) is an (N,) array, and the kinematics come from
the shared :class:`~panto_ros.model.kinematics.KinematicsTable` for all N angles in one look-up.
The step is the one of :class:`~panto_ros.sim.stepper.CoupledStepper`, with the same semantics:
at t_n the host reads :meth:`BatchStepper.damper_kinematics`, obtains F_d(t_n) and k_c(t_n) for
every case and calls :meth:`BatchStepper.step`, which advances one ODE3 step (Simulink's ode3,
Bogacki-Shampine without its error estimate) with both held.

Why a second form of the right-hand side: the scalar closure of
:meth:`~panto_ros.model.pantograph.Pantograph._make_rhs` is written for CPython floats (about
3 us a call; numpy on scalars would be several times slower and the 1 kHz nodes use it), while
here every operation is one numpy call over N cases (about 1 us for N up to a few hundred), so
a step costs the same for 1 or 200 cases.  The expressions are the same equations with the
same order of operations, so a batch equals the scalar stepper to the last bit except where
numpy's cos, tanh or power differ from libm's in the last bit (``test_batch`` checks <= 1e-9
relative for every scenario and damper, through the shielding zone, the base stop and loss of
contact).  Keeping the order matters: with the full model's |x_dot|^(2/3) law a pantograph at
rest turns rounding noise in x_dot into force differences a million times larger.  The damper laws are
damper.py's array law functions with one value per case (:func:`array_law`; a model without
an array form is called per case), the catenary is Eq. 23 per case's speed.

The batch integrates both couplings of :func:`panto_ros.sim.runner.run`: ``sampled`` (inputs
held over a step, as sim_node and a bench) and ``internal`` (the damper law and k_c at every
ODE3 stage, with the sub-steps near the base stop applied only to the cases near it);
:func:`run_batch` refuses a batch whose cases resolve to different couplings
(:func:`panto_ros.sim.runner.resolve_coupling`).

:func:`run_batch` is the embedded runner for a batch (:func:`panto_ros.sim.runner.run` for one
case); when numba imports it runs the batches it covers as one compiled loop
(:mod:`panto_ros.sim.compiled`, the scalar step's expressions: equal to the scalar runs bit for
bit) and this numpy form otherwise.  It stores only the state, the stage-1 accelerations and the two held inputs per step
(8 numbers per case and step) and derives every output of
:class:`~panto_ros.sim.stepper.Sample` afterwards, vectorised over all steps and cases
(:meth:`BatchResult.field`, :meth:`BatchResult.series`).
"""
from __future__ import annotations

import math
import time
from typing import Any, Sequence

import numpy as np

from panto_ros.errors import ModelError

BYTES_PER_CASE_STEP = 8 * 8 + 6 * 8
"""Memory of one case and step in :func:`run_batch` [bytes]: the stored state, accelerations and
inputs (8 float64) plus the transient arrays of the output and metric stage (about 6 more)."""


def _arr(values: Sequence[float]) -> np.ndarray:
    return np.array([float(v) for v in values], dtype=float)


class BatchStepper:
    """Fixed-step ODE3 integration of N :class:`~panto_ros.model.pantograph.Pantograph` models.

    Parameters
    ----------
    models : sequence of Pantograph
        One per case; all must use the same kinematics table (the same geometry, masses and
        mounting: :func:`~panto_ros.model.kinematics.shared_table` gives them one).
    y0s : sequence of tuples
        Initial states (alpha [rad], alpha_dot [rad/s], y_h [m], y_h_dot [m/s]).
    h : float
        Step [s] (1e-3: the paper's 1 kHz).
    method : str
        'ode3' only (the batch exists for the paper's integrator).
    t0 : float
        Initial time [s].
    n_steps : int, optional
        Keep the history of this many steps (for :func:`run_batch`).
    """

    def __init__(self, models: Sequence[Any], y0s: Sequence[Sequence[float]], h: float = 1e-3,
                 method: str = 'ode3', t0: float = 0.0, n_steps: int | None = None) -> None:
        if method != 'ode3':
            raise ValueError(f'the batch stepper integrates with ode3 only, not {method!r}')
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError(f'step h = {h!r} must be finite and > 0')
        models = list(models)
        if not models or len(models) != len(y0s):
            raise ValueError(f'{len(models)} models and {len(y0s)} initial states')
        tab = models[0]._table
        if tab is None or any(m._table is not tab for m in models):
            raise ValueError('the cases of a batch must share one kinematics table '
                             '(same geometry, masses and mounting)')
        self.models, self.h, self.t0, self.n, self.N = models, float(h), float(t0), 0, len(models)
        self.table = tab
        # (n - 1, 16): one row per cell; the transposed copy is made once per table (it cost
        # ~5 ms a batch, more than a 1 s single-case compiled run); never written to
        R = getattr(tab, '_batch_rows', None)
        if R is None:
            R = np.ascontiguousarray(tab.arrays().T)
            tab._batch_rows = R
        self._R = R
        self._a0, self._inv_da, self._n_last = tab.a0, tab.inv_da, tab.n - 1
        self._exact = tab.kin.eval
        M = models
        self.s0 = _arr(m.params.damper.s0 for m in M)
        self.k_h, self.c_h, self.l_h = _arr(m.k_h for m in M), _arr(m.c_h for m in M), _arr(m.l_h for m in M)
        self.m_h = _arr(m.m_h for m in M)
        self.y_c = _arr(m.y_c for m in M)
        self._F_aero, self._W_h = _arr(m.F_aero for m in M), _arr(m.W_h for m in M)
        self._F_up = _arr(m.F_u + m.W_h for m in M)
        self.y_stop, self.k_stop, self.c_stop = (_arr(m.y_stop for m in M), _arr(m.k_stop for m in M),
                                                 _arr(m.c_stop for m in M))
        M_fric = _arr(m.M_fric for m in M)
        self._fric = M_fric if np.any(M_fric > 0.0) else None
        self._w_fric = np.where(M_fric > 0.0, _arr(m.w_fric if m.M_fric > 0 else 1.0 for m in M), 1.0)
        # actuator level lambda(t): constant before min(t_switch + dead_time) and, for ideal
        # steps (tau = 0), after max(t_switch + dead_time)
        c = [m.command for m in M]
        self._lv0, self._lv1 = _arr(x.level0 for x in c), _arr(x.level1 for x in c)
        self._t_on = _arr(x.t_switch for x in c) + _arr(m.dead_time for m in M)
        self._tau = _arr(m.tau for m in M)
        self._lam_const = all(x.level0 == x.level1 for x in c)
        self._t_first = float(self._t_on.min())
        self._t_last = float(self._t_on.max()) if np.all(self._tau <= 0.0) else math.inf
        self._F_ext = [(j, m.F_ext) for j, m in enumerate(M) if m.F_ext is not None]
        self._dy_c = [(j, m.dy_c) for j, m in enumerate(M) if m.dy_c is not None]
        # y_e(alpha) increases over the table: y_e < y_stop only below the angle of the highest
        # y_stop, i.e. below the table coordinate u_stop (checked on the look-up's minimum)
        ye, dye = self._R[:, 0], self._R[:, 8]
        self._u_stop = math.inf
        if np.all(dye > 0.0):
            self._u_stop = float(np.searchsorted(ye, self.y_stop.max())) + 1.0
        N = self.N
        self._u_min = -math.inf
        self._K = [np.empty((4, N)) for _ in range(3)]
        self._Ys = np.empty((4, N))
        self._tmp = np.empty((4, N))
        y = np.array([[float(v) for v in y0] for y0 in y0s], dtype=float).T.copy()
        if n_steps is not None:
            self.hist = np.empty((n_steps + 1, 4, N))
            self.acc = np.empty((n_steps, 2, N))
            self.hist[0] = y
            self.y = self.hist[0]
        else:
            self.hist = self.acc = None
            self._ping = [y, np.empty((4, N))]
            self.y = y
        self._q = self.lookup(self.y[0])
        self._q_u_min = self._u_min

    def restart(self, y: np.ndarray, t0: float) -> None:
        """Start again from the state y (4, N) at time t0 [s] (no history kept)."""
        if self.hist is not None:
            raise ValueError('restart is for a stepper without history')
        self.t0, self.n = float(t0), 0
        self._ping[0][...] = y
        self.y = self._ping[0]
        self._q = self.lookup(self.y[0])
        self._q_u_min = self._u_min

    @property
    def t(self) -> float:
        """Current time [s] (t0 + n h)."""
        return self.t0 + self.n * self.h

    # -- kinematics -----------------------------------------------------------------------------
    def lookup(self, alpha: np.ndarray) -> np.ndarray:
        """(y_e, k4, s, k5, J_f, U_f, G_f, dk4/dalpha) at the angles alpha, shape (8,) + alpha.shape.

        The table's linear interpolation ``v + r dv`` (the same numbers as the scalar look-up);
        angles outside the table are evaluated exactly, as there.
        """
        u = alpha - self._a0
        u *= self._inv_da
        lo = u.min()
        self._u_min = lo
        if not (lo >= 0.0 and u.max() < self._n_last):     # outside the table, or NaN
            return self._lookup_outside(alpha, u)
        i = u.astype(np.intp)
        T = self._R.take(i, axis=0)
        q = T[..., 8:]
        if u.ndim == 1:
            u -= i
            q *= u[:, None]
            q += T[:, :8]
            return q.T
        q *= (u - i)[..., None]
        q += T[..., :8]
        return np.moveaxis(q, -1, 0)

    def _lookup_outside(self, alpha: np.ndarray, u: np.ndarray) -> np.ndarray:
        self._u_min = -math.inf
        bad = ~((u >= 0.0) & (u < self._n_last))
        i = np.where(bad, 0, u).astype(np.intp)
        T = self._R[i]
        q = np.moveaxis(T[..., 8:] * (np.where(bad, 0.0, u) - i)[..., None] + T[..., :8], -1, 0)
        for idx in zip(*np.nonzero(bad)):
            a = float(alpha[idx])
            if not math.isfinite(a):          # a non-finite state: step() refuses it
                q[(slice(None),) + idx] = math.nan
                continue
            st = self._exact(a)
            q[(slice(None),) + idx] = (st.y_e, st.k4, st.s, st.k5, st.J_f, st.U_f, st.G_f, -st.k10)
        return q

    def damper_kinematics(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(s [m], s_dot [m/s], x [m], x_dot [m/s]) of every case at the current state (Eqs. 10, 43)."""
        q = self._q
        s_dot = q[3] * self.y[1]
        return q[2], s_dot, q[2] - self.s0, s_dot

    # -- the step -------------------------------------------------------------------------------
    def _levels(self, t: float) -> np.ndarray:
        """lambda(t) of every case (:meth:`~panto_ros.model.pantograph.Pantograph.actuator_level`)."""
        if self._lam_const or t < self._t_first:
            return self._lv0
        if t >= self._t_last:
            return self._lv1
        te = t - self._t_on
        with np.errstate(over='ignore', divide='ignore', invalid='ignore'):
            lag = self._lv1 + (self._lv0 - self._lv1) * np.exp(-te / np.where(self._tau > 0, self._tau, 1.0))
        return np.where(te < 0.0, self._lv0, np.where(self._tau <= 0.0, self._lv1, lag))

    def _rhs(self, t: float, Y: np.ndarray, q: np.ndarray, F_d: np.ndarray, k_c: np.ndarray,
             K: np.ndarray) -> np.ndarray:
        """dY/dt into K (Eqs. 8, 11, 21, 22 with the base stop and the actuator level)."""
        w, y_h, v_h = Y[1], Y[2], Y[3]
        y_e, k4, k5, J, U_f, G_f = q[0], q[1], q[3], q[4], q[5], q[6]
        v_e = k4 * w
        F_s = y_h - y_e
        F_s -= self.l_h
        F_s *= self.k_h
        F_s += self.c_h * (v_h - v_e)                     # suspension force on E (Eq. 8)
        pen = y_h - self.y_c
        if self._dy_c:
            pen -= self._wire(t)                          # wire-height disturbance
        F_head = -F_s
        F_head -= self._W_h
        F_head += self._F_aero
        np.maximum(pen, 0.0, out=pen)
        pen *= k_c                                        # contact force (Eq. 22)
        F_head -= pen
        if self._F_ext:
            for j, f in self._F_ext:
                F_head[j] += f(t)
        np.divide(F_head, self.m_h, out=K[3])             # Eq. 21
        Q = k4 * self._F_up
        Q += G_f
        Q *= self._levels(t)
        Q -= G_f                                          # lambda M_ideal - G_f (Eq. 16)
        F_s *= k4
        Q += F_s
        Q -= k5 * F_d
        if self._u_min < self._u_stop:                    # base stop (some y_e may be below y_stop)
            d = self.y_stop - y_e
            F_st = self.k_stop * d - self.c_stop * v_e
            Q += np.where((d > 0.0) & (F_st > 0.0), k4 * F_st, 0.0)
        if self._fric is not None:
            Q -= self._fric * np.tanh(w / self._w_fric)
        U_f = U_f * w
        U_f *= w
        Q -= U_f
        np.divide(Q, J, out=K[1])                         # Eq. 11
        K[0] = w
        K[2] = v_h
        return K

    def _wire(self, t: float) -> np.ndarray:
        dy = np.zeros(self.N)
        for j, f in self._dy_c:
            dy[j] = f(t)
        return dy

    def step(self, F_d: np.ndarray, k_c: np.ndarray, internal: tuple | None = None) -> None:
        """Advance every case one step with F_d [N] and k_c [N/m] (arrays of N) held.

        ``internal = (law, k_c_of_t)`` instead evaluates the damper ``law(x, x_dot)`` and
        ``k_c_of_t(t)`` (arrays of N) at the 2nd and 3rd stage too, F_d and k_c being their
        values at the step's start: the ``internal`` coupling of
        :meth:`~panto_ros.sim.stepper.CoupledStepper.step_internal`.

        Raises
        ------
        ModelError
            If a new state is not finite (a non-finite input makes it so), naming the cases;
            the state is left unchanged.
        """
        n, h, Y = self.n, self.h, self.y
        t = self.t0 + n * h
        K1, K2, K3 = self._K
        Ys, tmp = self._Ys, self._tmp
        self._u_min = self._q_u_min               # the stage-1 look-up's minimum (base stop)
        self._rhs(t, Y, self._q, F_d, k_c, K1)
        hh = 0.5 * h
        np.multiply(K1, hh, out=Ys)
        Ys += Y
        q = self.lookup(Ys[0])
        if internal is not None:
            F_d, k_c = internal[0](q[2] - self.s0, q[3] * Ys[1]), internal[1](t + hh)
        self._rhs(t + hh, Ys, q, F_d, k_c, K2)
        h3 = 0.75 * h
        np.multiply(K2, h3, out=Ys)
        Ys += Y
        q = self.lookup(Ys[0])
        if internal is not None:
            F_d, k_c = internal[0](q[2] - self.s0, q[3] * Ys[1]), internal[1](t + h3)
        self._rhs(t + h3, Ys, q, F_d, k_c, K3)
        np.multiply(K1, 2.0, out=tmp)
        tmp += 3.0 * K2
        tmp += 4.0 * K3
        tmp *= h / 9.0
        if self.hist is not None:
            y_new = self.hist[n + 1]
            self.acc[n, 0] = K1[1]
            self.acc[n, 1] = K1[3]
        else:
            y_new = self._ping[(n + 1) % 2]
        np.add(Y, tmp, out=y_new)
        if not math.isfinite(y_new.sum()):
            bad = np.flatnonzero(~np.isfinite(y_new).all(axis=0)).tolist()
            raise ModelError(f'state became non-finite at t = {t:.4f} s in case(s) {bad}')
        self.y = y_new
        self._q = self.lookup(y_new[0])
        self._q_u_min = self._u_min
        self.n = n + 1


def catenary_stiffness(catenaries: Sequence[Any], t: np.ndarray) -> np.ndarray:
    """k_c [N/m] of Eq. 23 for every case's catenary (speed, start position) at the times t [s].

    Returns shape (len(t), len(catenaries)); the same collected form as
    :meth:`panto_ros.model.catenary.Catenary.k_at`.
    """
    K = np.array([c._K for c in catenaries]).T           # (4, N): K0, Kc, Kd, Kcc
    wc, wd = _arr(c._wc for c in catenaries), _arr(c._wd for c in catenaries)
    x = _arr(c.x0 for c in catenaries) + np.multiply.outer(t, _arr(c.v for c in catenaries))
    cc = np.cos(wc * x)
    return K[0] + (K[1] + K[3] * cc) * cc + K[2] * np.cos(wd * x)


class BatchResult:
    """Time series of a batch: :meth:`field` for one output over all cases, :meth:`series` for
    one case in the layout of :class:`~panto_ros.sim.runner.RunResult`."""

    def __init__(self, stepper: BatchStepper, F_d: np.ndarray, k_c: np.ndarray, setups: Sequence[Any],
                 dampers: Sequence[Any], wall_time: float, coupling: str = 'sampled',
                 path: str = 'numpy') -> None:
        n = stepper.n
        self.coupling = coupling
        self.path = path
        """'compiled' (:mod:`panto_ros.sim.compiled`) or 'numpy': which integrated the batch."""
        self.stepper, self.setups, self.dampers = stepper, list(setups), list(dampers)
        self.h, self.n_steps, self.N, self.wall_time = stepper.h, n, stepper.N, wall_time
        self.t = stepper.t0 + np.arange(n) * stepper.h
        self.state = stepper.hist[:n]                     # (n, 4, N) at the step starts
        self.acc = stepper.acc[:n]
        self.F_d, self.k_c = F_d[:n], k_c[:n]
        self._q: np.ndarray | None = None

    def _kin(self) -> np.ndarray:
        if self._q is None:
            self._q = self.stepper.lookup(self.state[:, 0, :])
        return self._q

    def field(self, name: str) -> np.ndarray:
        """Output ``name`` (a :data:`~panto_ros.sim.stepper.SAMPLE_FIELDS` name, 'x' or 'x_dot')
        of every case, shape (n_steps, N)."""
        S = self.state
        if name == 't':
            return np.repeat(self.t[:, None], self.N, axis=1)
        simple = {'alpha': S[:, 0], 'alpha_dot': S[:, 1], 'y_h': S[:, 2], 'y_h_dot': S[:, 3],
                  'alpha_ddot': self.acc[:, 0], 'y_h_ddot': self.acc[:, 1], 'F_d': self.F_d,
                  'k_c': self.k_c}
        if name in simple:
            return simple[name]
        if name == 'F_c':
            pen = S[:, 2] - self.stepper.y_c
            for j, f in self.stepper._dy_c:
                pen[:, j] -= np.array([f(float(tt)) for tt in self.t])
            return np.where(pen > 0.0, self.k_c * pen, 0.0)
        q = self._kin()
        w = S[:, 1]
        if name == 'y_e':
            return q[0]
        if name == 'y_e_dot':
            return q[1] * w
        if name == 'y_e_ddot':
            return q[1] * self.acc[:, 0] + q[7] * w * w
        if name == 's':
            return q[2]
        if name in ('s_dot', 'x_dot'):
            return q[3] * w
        if name == 'x':
            return q[2] - self.stepper.s0
        raise KeyError(f'unknown output {name!r}')

    def series(self, j: int) -> dict[str, np.ndarray]:
        """Every output of case j (keys as :attr:`panto_ros.sim.runner.RunResult.series`)."""
        from panto_ros.sim.stepper import SAMPLE_FIELDS
        return {name: np.ascontiguousarray(self.field(name)[:, j])
                for name in SAMPLE_FIELDS + ('x', 'x_dot')}

    def run_result(self, j: int) -> Any:
        """Case j as a :class:`~panto_ros.sim.runner.RunResult` (wall time: its share of the batch)."""
        from panto_ros.sim.runner import RunResult
        return RunResult(self.series(j), self.setups[j], self.dampers[j], self.h, 'ode3', self.coupling,
                         self.wall_time / self.N)


def array_law(models: Sequence[Any]) -> Any:
    """F_d(x, x_dot) [N] of N stateless base damper models on arrays of N, or None.

    The laws are damper.py's own array functions (:func:`~panto_ros.model.damper.simplified_force`,
    :func:`~panto_ros.model.damper.full_force`; ``linear`` is C_lin x_dot) with each case's C0,
    F_const, b-c-d level, v_t, K_ab and k13 as arrays, so there is one home for the physics.
    None (the batch then calls each model's scalar ``force`` per step) if the models are not
    all of one of those exact classes or do not share one :class:`~panto_ros.model.damper.OrificeTable`
    (covering, compression law, orifice geometry).
    """
    from panto_ros.model.damper import FullDamper, LinearDamper, SimplifiedDamper, full_force, simplified_force
    models = list(models)
    cls = type(models[0]) if models else None
    if cls not in (LinearDamper, SimplifiedDamper, FullDamper) or any(type(m) is not cls for m in models):
        return None
    if cls is LinearDamper:
        C = _arr(m.C_lin for m in models)
        return lambda x, xdot: C * xdot
    tab = models[0].table
    if any(m.table != tab for m in models):
        return None
    lvl = _arr(m.bcd_level for m in models)
    if cls is SimplifiedDamper:
        C0, Fc, v_t = _arr(m.C0 for m in models), _arr(m.F_const for m in models), _arr(m.v_sat for m in models)
        return lambda x, xdot: simplified_force(x, xdot, tab, C0, Fc, lvl, v_t)
    K_ab, k13 = _arr(m.K_ab for m in models), _arr(m.k13 for m in models)
    return lambda x, xdot: full_force(x, xdot, tab, K_ab, k13, lvl, libm_pow=True)


def _force_law(models: Sequence[Any], temps: Sequence[Any]) -> Any:
    """F_d(x, x_dot) of stateless models on arrays: :func:`array_law`, else each model's scalar
    ``force`` per case."""
    law = array_law(models)
    if law is not None:
        return law

    def per_case(x: np.ndarray, x_dot: np.ndarray) -> np.ndarray:
        return np.array([m.force(a, b, T) for m, a, b, T in zip(models, x.tolist(), x_dot.tolist(), temps)])
    return per_case


def _k_c_of_t(catenaries: Sequence[Any]) -> Any:
    """k_c(t) [N/m] of every catenary at one time t [s], an array (Eq. 23, the expressions of
    :func:`catenary_stiffness`)."""
    K = np.array([c._K for c in catenaries]).T
    wc, wd = _arr(c._wc for c in catenaries), _arr(c._wd for c in catenaries)
    x0, v = _arr(c.x0 for c in catenaries), _arr(c.v for c in catenaries)

    def k_c(t: float) -> np.ndarray:
        x = x0 + t * v
        cc = np.cos(wc * x)
        return K[0] + (K[1] + K[3] * cc) * cc + K[2] * np.cos(wd * x)
    return k_c


def _substep(stepper: BatchStepper, idx: np.ndarray, Y0: np.ndarray, t: float, m: int,
             setups: Sequence[Any], models: Sequence[Any], cache: dict) -> None:
    """Replace the cases idx of the step just taken from state Y0 (4, len(idx)) at t by m
    internal-coupling sub-steps of h/m (:meth:`~panto_ros.sim.stepper.CoupledStepper.step_substeps`).
    The sub-batch of a set of cases is built once (``cache``) and restarted."""
    key = tuple(idx.tolist())
    if key not in cache:
        sm = [models[j] for j in key]
        law = _force_law(sm, [setups[j].temperature_c for j in key])
        kc = _k_c_of_t([setups[j].catenary for j in key])
        cache[key] = (BatchStepper([setups[j].model for j in key], Y0.T.tolist(), h=stepper.h / m),
                      law, kc)
    fine, law, kc = cache[key]
    fine.restart(Y0, t)
    for _ in range(m):
        _, _, x, x_dot = fine.damper_kinematics()
        fine.step(law(x, x_dot), kc(fine.t), internal=(law, kc))
    stepper.y[:, idx] = fine.y
    stepper._q = stepper.lookup(stepper.y[0])
    stepper._q_u_min = stepper._u_min


def run_batch(setups: Sequence[Any], dampers: Sequence[Any] | None = None, *, h: float = 1e-3,
              case: int | None = None, coupling: str = 'sampled', substeps: int | None = None,
              compiled: bool | None = None) -> BatchResult:
    """Run N scenario set-ups of equal duration together (the batch form of
    :func:`panto_ros.sim.runner.run` with ``coupling='sampled'``).

    Parameters
    ----------
    setups : sequence of Setup
        From :func:`panto_ros.sim.scenarios.build`, sharing one kinematics table.
    dampers : sequence of DamperModel or str, optional
        One per set-up (default each parameter set's model and case).
    h : float
        Step [s].
    coupling : str
        'sampled' (default), 'internal' or 'auto', as :func:`panto_ros.sim.runner.run`
        (:func:`~panto_ros.sim.runner.resolve_coupling`); every case must resolve to the same.
    substeps : int
        With 'internal': sub-steps of a step in which a case's E may touch or leave the base
        stop (the criterion of :func:`panto_ros.sim.runner.run`; only those cases are sub-stepped).
    compiled : bool, optional
        Use the compiled path (:mod:`panto_ros.sim.compiled`, numba) for a batch it covers: None (default) when numba imports, False never (the numpy path), True as None
        (it falls back to numpy where it does not apply).

    Raises
    ------
    ValueError
        If the cases resolve to different couplings, or the set-ups' durations differ.
    """
    from panto_ros.model.damper import DamperModel, make_damper
    from panto_ros.sim.runner import EVENT_SUBSTEPS, resolve_coupling
    setups = list(setups)
    if dampers is None:
        dampers = [None] * len(setups)
    models = [d if isinstance(d, DamperModel) else make_damper(d, s.params, case=case)
              for d, s in zip(dampers, setups)]
    resolved = [resolve_coupling(coupling, s, m) for s, m in zip(setups, models)]
    if len(set(resolved)) != 1:
        raise ValueError(f'the cases of a batch must have one coupling; {coupling!r} resolves to '
                         + ', '.join(f'{c} (case(s) {[j for j, r in enumerate(resolved) if r == c]})'
                                     for c in sorted(set(resolved))))
    internal = resolved[0] == 'internal'
    m_sub = EVENT_SUBSTEPS if substeps is None else substeps
    if not (isinstance(m_sub, int) and m_sub >= 1):
        raise ValueError(f'substeps {substeps!r} must be an integer >= 1')
    for m in models:
        m.reset()
    n_steps = {int(round(s.duration / h)) for s in setups}
    if len(n_steps) != 1:
        raise ValueError(f'the set-ups of a batch must have one duration, got {sorted(n_steps)} steps')
    n = n_steps.pop()
    stepper = BatchStepper([s.model for s in setups], [s.y0 for s in setups], h=h, n_steps=n)
    t_wall = time.perf_counter()
    if compiled is not False:
        from panto_ros.sim import compiled as jit
        F_d, k_c = np.empty((n, len(setups))), np.empty((n, len(setups)))
        if jit.run(stepper, setups, models, F_d, k_c, internal=internal, substeps=m_sub):
            return BatchResult(stepper, F_d, k_c, setups, models, time.perf_counter() - t_wall,
                               coupling=resolved[0], path='compiled')
    k_c = catenary_stiffness([s.catenary for s in setups], stepper.t0 + np.arange(n) * h)
    F_d = np.empty((n, len(setups)))
    temps = [s.temperature_c for s in setups]
    t0 = stepper.t0
    kin, step = stepper.damper_kinematics, stepper.step
    if internal:
        law = _force_law(models, temps)
        inner = (law, _k_c_of_t([s.catenary for s in setups]))
        y_stop = np.array([s.params.base_stop.y_stop for s in setups])
        near, cache = None, {}
        for i in range(n):
            q, Y = stepper._q, stepper.y
            _, _, x, x_dot = kin()
            Fi = F_d[i]
            Fi[:] = law(x, x_dot)
            Y0 = Y.copy() if near is not None and near.any() else None
            step(Fi, k_c[i], internal=inner)
            if Y0 is not None:
                idx = np.flatnonzero(near)
                _substep(stepper, idx, Y0[:, idx], t0 + i * h, m_sub, setups, models, cache)
            if m_sub > 1:    # E within 0.1 mm plus three steps of travel of the stop (as run())
                near = np.abs(q[0] - y_stop) < 1e-4 + 3.0 * h * np.abs(q[1] * Y[1])
        return BatchResult(stepper, F_d, k_c, setups, models, time.perf_counter() - t_wall,
                           coupling='internal')
    law = array_law(models)
    for i in range(n):
        _, _, x, x_dot = kin()
        Fi = F_d[i]
        if law is not None:
            Fi[:] = law(x, x_dot)
        else:
            t = t0 + i * h
            xl, vl = x.tolist(), x_dot.tolist()
            Fi[:] = [m.step(t, a, b, T) for m, a, b, T in zip(models, xl, vl, temps)]
        step(Fi, k_c[i])
    return BatchResult(stepper, F_d, k_c, setups, models, time.perf_counter() - t_wall)
