"""The coupled step: one home for how the pantograph advances, whoever supplies the inputs.

The same :class:`CoupledStepper` runs in the embedded runner (everything in one process), in
sim_node (damper and catenary on topics) and in sweeps, so in lockstep all three give the same
numbers to the last bit.

Contract of a host (driver) at every step n, t_n = t0 + n h:

1. read :meth:`CoupledStepper.damper_kinematics` (s, s_dot, x, x_dot at t_n) and pass it to the
   damper -- a model in process, a damper node, or the bench bridge;
2. obtain the damper force F_d(t_n) [N] and the catenary stiffness k_c(t_n) [N/m];
3. call :meth:`CoupledStepper.step` (F_d, k_c): the state advances to t_(n+1) with both inputs
   held over the step (zero-order hold), the co-simulation semantics of a real bench, which
   delivers one force per cycle.  :attr:`CoupledStepper.sample` then holds the outputs at t_n.

``coupling='internal'`` instead evaluates an in-process damper and catenary at every stage of
the integrator (the monolithic model of the paper's Simulink diagram): the embedded runner's
default for raising and lowering, where the damper is stiff (:mod:`panto_ros.sim.runner`), and
the measure of the sampling error against the reference solver.  :meth:`CoupledStepper.step_substeps`
splits one step into sub-steps (E touching the base stop).
"""
from __future__ import annotations

import math
from math import isfinite
from typing import Any, Callable, NamedTuple

from panto_ros.errors import ModelError
from panto_ros.model.pantograph import Pantograph
from panto_ros.sim.integrators import METHODS


class Sample(NamedTuple):
    """Outputs at one time t [s] (the start of a step)."""

    t: float
    alpha: float
    alpha_dot: float
    alpha_ddot: float
    y_e: float
    y_e_dot: float
    y_e_ddot: float
    y_h: float
    y_h_dot: float
    y_h_ddot: float
    F_c: float
    F_d: float
    k_c: float
    s: float
    s_dot: float


SAMPLE_FIELDS = Sample._fields


class CoupledStepper:
    """Fixed-step integration of :class:`~panto_ros.model.pantograph.Pantograph`.

    Parameters
    ----------
    model : Pantograph
    y0 : tuple
        Initial state (alpha, alpha_dot, y_h, y_h_dot).
    h : float
        Step [s], 1e-3 by default (the paper's 1 kHz).
    method : str
        'ode3' (default, as the paper), 'rk4' or 'euler'.
    t0 : float
        Initial time [s].
    """

    def __init__(self, model: Pantograph, y0: tuple, h: float = 1e-3, method: str = 'ode3',
                 t0: float = 0.0) -> None:
        if method not in METHODS:
            raise ValueError(f'unknown integrator {method!r}; valid: {", ".join(METHODS)}')
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError(f'step h = {h!r} must be finite and > 0')
        self.model = model
        self.h = h
        self.method = method
        self.t0 = t0
        self.n = 0
        self.y = tuple(float(v) for v in y0)
        self._row: tuple | None = None
        self._rhs = model._rhs
        self._out = model._out
        self._probe = model._out.probe
        self._pr = self._probe(self.y[0])      # kinematics at the current state, once per step
        self._s0 = model.params.damper.s0
        self._ode3 = method == 'ode3'
        self._internal_key: tuple | None = None
        self._internal_rhs: Callable[..., tuple] | None = None

    @property
    def t(self) -> float:
        """Current time [s] (t0 + n h, no accumulated rounding)."""
        return self.t0 + self.n * self.h

    def damper_kinematics(self) -> tuple[float, float, float, float]:
        """(s [m], s_dot [m/s], x [m], x_dot [m/s]) at the current state (Eqs. 10, 43)."""
        s = self._pr[2]
        s_dot = self._pr[3] * self.y[1]
        return s, s_dot, s - self._s0, s_dot

    def step(self, F_d: float, k_c: float, rhs: Callable[..., tuple] | None = None) -> tuple:
        """Advance one step with F_d [N] and k_c [N/m] held; return the outputs at its start.

        Returns the row of :class:`Sample` fields as a plain tuple (fast); :attr:`sample`
        gives it as a :class:`Sample`.

        Raises
        ------
        ModelError
            If an input or the new state is not finite (the state is left unchanged).
        """
        chk = F_d + k_c
        if chk - chk != 0.0:                 # NaN or inf (x - x is NaN only for those)
            raise ModelError(f'non-finite input at t = {self.t:.4f} s: F_d = {F_d!r}, k_c = {k_c!r}')
        n, h, y = self.n, self.h, self.y
        t = self.t0 + n * h
        if rhs is None:
            rhs = self._rhs
        k1 = rhs(t, y, F_d, k_c)
        if self._ode3:
            hh = 0.5 * h
            k2 = rhs(t + hh, (y[0] + hh * k1[0], y[1] + hh * k1[1],
                              y[2] + hh * k1[2], y[3] + hh * k1[3]), F_d, k_c)
            h3 = 0.75 * h
            k3 = rhs(t + h3, (y[0] + h3 * k2[0], y[1] + h3 * k2[1],
                              y[2] + h3 * k2[2], y[3] + h3 * k2[3]), F_d, k_c)
            h9 = h / 9.0
            y_new = (y[0] + h9 * (2.0 * k1[0] + 3.0 * k2[0] + 4.0 * k3[0]),
                     y[1] + h9 * (2.0 * k1[1] + 3.0 * k2[1] + 4.0 * k3[1]),
                     y[2] + h9 * (2.0 * k1[2] + 3.0 * k2[2] + 4.0 * k3[2]),
                     y[3] + h9 * (2.0 * k1[3] + 3.0 * k2[3] + 4.0 * k3[3]))
        else:
            y_new = METHODS[self.method](lambda tt, yy: rhs(tt, yy, F_d, k_c), t, y, h)
        chk = y_new[0] + y_new[1] + y_new[2] + y_new[3]
        if chk - chk != 0.0:
            raise ModelError(f'state became non-finite at t = {t:.4f} s (F_d = {F_d}, k_c = {k_c})')
        row = self._out(t, y, k1, F_d, k_c, self._pr)
        self._row = row
        self.y = y_new
        self._pr = self._probe(y_new[0])
        self.n = n + 1
        return row

    @property
    def sample(self) -> Sample | None:
        """Outputs at the start of the last step taken (None before the first)."""
        return Sample(*self._row) if self._row is not None else None

    def step_substeps(self, damper: Any, k_c_of_t: Callable[[float], float], m: int,
                      temperature_c: float | None = None) -> tuple:
        """Advance one step h as ``m`` internal-coupling sub-steps of h/m (an event inside the
        step, e.g. E touching the base stop, whose force jumps); return the row at its start.

        The step count and the time grid are those of ``m = 1``: the outputs stay at t0 + n h.
        """
        fine = CoupledStepper(self.model, self.y, h=self.h / m, method=self.method, t0=self.t)
        row = fine.step_internal(damper, k_c_of_t, temperature_c)
        for _ in range(m - 1):
            fine.step_internal(damper, k_c_of_t, temperature_c)
        self._row = row
        self.y = fine.y
        self._pr = fine._pr
        self.n += 1
        return row

    def step_internal(self, damper: Any, k_c_of_t: Callable[[float], float],
                      temperature_c: float | None = None) -> tuple:
        """Advance one step evaluating the (stateless) damper and k_c at every stage."""
        key = (id(damper), id(k_c_of_t), temperature_c)
        if self._internal_key != key:
            self._internal_rhs = self.model._make_rhs(damper.force, k_c_of_t, temperature_c)
            self._internal_key = key
        s, s_dot, x, x_dot = self.damper_kinematics()
        t = self.t
        return self.step(damper.force(x, x_dot, temperature_c), k_c_of_t(t), rhs=self._internal_rhs)
