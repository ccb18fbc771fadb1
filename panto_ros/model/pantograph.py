"""Equations of motion of the framework, head, contact, uplift and base stop (Eqs. 5-22).

State ``y = (alpha, alpha_dot, y_h, y_h_dot)`` in rad, rad/s, m, m/s.  Inputs held over a step
by the co-simulation (the same on every host: embedded runner, sim_node, sweeps): the damper
force F_d [N, tension positive] and the catenary stiffness k_c [N/m].

Framework (Eq. 11, derived from T and U of the links)::

    J_f(alpha) alpha_ddot + U_f(alpha) alpha_dot^2 = lambda(t) M_ideal(alpha) - G_f(alpha)
        + k4 (F_s + F_stop) - k5 F_d - M_fric

    F_s    = k_h (y_h - y_e - l_h) + c_h (y_h_dot - y_e_dot)    suspension force on E (Eq. 8)
    M_ideal = G_f + k4 (F_u + m_h g)                            ideal uplift (Eq. 16)
    F_stop = max(0, k_stop (y_stop - y_e) - c_stop y_e_dot) if y_e < y_stop   base stop

Head (Eqs. 21-22)::

    m_h y_h_ddot = -F_s - F_c - m_h g + F_aero + F_ext(t)
    F_c = k_c (y_h - y_c) if y_h >= y_c else 0

Departures from the printed equations, and why:

* Eq. 6 lacks the upper arm's own ``m4 l_m4^2 theta1_dot^2`` term -- or, equivalently, Eq. 6 is
  exact if J4 is taken about the elbow C.  Here J4 is about the upper arm's centre and the term
  is written out; the cosine argument is ``alpha - (theta1 - beta)``, the angle between the two
  arms' directions (the printed ``alpha + theta1 - beta`` is mis-signed for our angle
  convention).  Eqs. 12-13 follow from this T (U_f = J_f'/2).
* Eqs. 8 and 15 disagree in the sign of the head bracket and put ``+m_h g`` on the frame.
  Gravity acts on the head here (Eq. 21 then has ``-m_h g``), the frame receives
  ``+k4 F_s`` (a compressed suspension pushes E down), and the ideal uplift of Eq. 16 carries
  the head's weight, so every static equilibrium in contact has F_c = F_u.
* With F_d a tension, the generalised force is ``-k5 F_d`` (Eq. 8); compression (raising) gives
  F_d < 0 so the damper resists raising, as it must.
* Eq. 14's C_f alpha_dot term is the damper's contribution; it is not added twice.
* The actuator level lambda(t) in [0, 1] scales the ideal uplift: 1 in operation, a step to 1
  when raising, to 0 when lowering; ``actuator.tau``/``dead_time`` turn the ideal step into the
  pneumatic first-order lag with dead time that the paper names as the next thing to model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

from panto_ros.model.kinematics import Kinematics, KinematicsTable, shared_table
from panto_ros.model.params import G, PantographParams

State = tuple  # (alpha, alpha_dot, y_h, y_h_dot)


@dataclass
class ActuatorCommand:
    """Uplift command: level ``level0`` before ``t_switch`` [s], ``level1`` after (0..1)."""

    level0: float = 1.0
    level1: float = 1.0
    t_switch: float = 0.0


class Pantograph:
    """Right-hand side of the pantograph ODE with sampled damper force and catenary stiffness.

    Parameters
    ----------
    params : PantographParams
    y_c : float
        Contact-wire height at rest [m].
    speed : float
        Train speed [m/s] (only the aerodynamic-uplift extension uses it here).
    command : ActuatorCommand
    F_ext : callable, optional
        External vertical force on the head F_ext(t) [N] (force-pulse scenario).
    dy_c : callable, optional
        Wire-height disturbance dy_c(t) [m] (displacement-pulse scenario).
    table : bool or KinematicsTable
        Use the dense kinematics table (fast; shared between models of the same kinematics, see
        :func:`~panto_ros.model.kinematics.shared_table`) instead of the exact evaluation, or
        this table.
    """

    def __init__(self, params: PantographParams, y_c: float, speed: float = 0.0,
                 command: ActuatorCommand | None = None,
                 F_ext: Optional[Callable[[float], float]] = None,
                 dy_c: Optional[Callable[[float], float]] = None,
                 table: bool | KinematicsTable = True) -> None:
        self.params = params
        self.kin = Kinematics(params)
        if isinstance(table, KinematicsTable):
            self._table = table
        else:
            self._table = shared_table(self.kin) if table else None
        h, a, b = params.head, params.actuator, params.base_stop
        self.m_h, self.k_h, self.c_h, self.l_h = h.m_h, h.k_h, h.c_h, h.l_h
        self.F_u = a.F_u
        self.W_h = h.m_h * G
        self.y_c = y_c
        self.speed = speed
        self.F_aero = a.aero_c2 * (speed * 3.6) ** 2
        self.M_fric, self.w_fric = a.hinge_friction, a.friction_omega
        self.tau, self.dead_time = a.tau, a.dead_time
        self.y_stop, self.k_stop, self.c_stop = b.y_stop, b.k_stop, b.c_stop
        self.command = command or ActuatorCommand()
        self.F_ext = F_ext
        self.dy_c = dy_c
        self._rhs = self._make_rhs()
        self._out = self._make_out()

    # -- inputs -----------------------------------------------------------------------------
    def actuator_level(self, t: float) -> float:
        """lambda(t): the ideal step, or a first-order lag tau with dead time after t_switch."""
        c = self.command
        te = t - c.t_switch - self.dead_time
        if te < 0.0:
            return c.level0
        if self.tau <= 0.0:
            return c.level1
        return c.level1 + (c.level0 - c.level1) * math.exp(-te / self.tau)

    def lookup(self, alpha: float) -> tuple:
        """(y_e, k4, s, k5, J_f, U_f, G_f) at alpha, from the table or exact."""
        if self._table is not None:
            return self._table.lookup(alpha)
        st = self.kin.eval(alpha)
        return st.y_e, st.k4, st.s, st.k5, st.J_f, st.U_f, st.G_f

    def wire_height(self, t: float) -> float:
        """y_c(t) [m]: rest height plus the disturbance."""
        return self.y_c + (self.dy_c(t) if self.dy_c is not None else 0.0)

    # -- equations --------------------------------------------------------------------------
    def rhs(self, t: float, y: State, F_d: float, k_c: float) -> State:
        """dy/dt at time t [s] for state y with damper force F_d [N] and stiffness k_c [N/m].

        The body is built once by :meth:`_make_rhs` as a closure over the constants (and the
        kinematics table inlined): the 1 kHz loop calls it three times a step.
        """
        return self._rhs(t, y, F_d, k_c)

    def _make_rhs(self, damper_force: Optional[Callable[..., float]] = None,
                  k_c_of_t: Optional[Callable[[float], float]] = None,
                  temperature_c: float | None = None) -> Callable[[float, State, float, float], State]:
        """The right-hand side as a closure.

        With ``damper_force`` (a stateless F_d(x, x_dot, T)) and ``k_c_of_t`` given, the damper
        and the catenary are evaluated inside, at every call (the monolithic model); the F_d and
        k_c arguments are then ignored.
        """
        internal = damper_force is not None
        s0 = self.params.damper.s0
        k_h, c_h, l_h, m_h, W_h = self.k_h, self.c_h, self.l_h, self.m_h, self.W_h
        F_up = self.F_u + self.W_h
        F_aero = self.F_aero
        y_stop, k_stop, c_stop = self.y_stop, self.k_stop, self.c_stop
        M_fric, w_fric = self.M_fric, self.w_fric
        y_c0, dy_c, F_ext = self.y_c, self.dy_c, self.F_ext
        level = self.actuator_level
        c = self.command
        constant_level = c.level0 == c.level1
        lam0 = c.level0
        tanh = math.tanh
        tab = self._table
        if tab is not None:
            cells, cell, a0, inv_da, n_last = tab.cells, tab.cell, tab.a0, tab.inv_da, tab.n - 1
        exact = self.kin.eval

        def rhs(t: float, y: State, F_d: float, k_c: float) -> State:
            alpha, w, y_h, v_h = y
            u = (alpha - a0) * inv_da if tab is not None else -1.0
            i = int(u)
            if u >= 0.0 and i < n_last:
                cl = cells[i] or cell(i)
                r = u - i
                y_e = cl[0] + r * cl[1]
                k4 = cl[2] + r * cl[3]
                k5 = cl[6] + r * cl[7]
                J = cl[8] + r * cl[9]
                U_f = cl[10] + r * cl[11]
                G_f = cl[12] + r * cl[13]
                if internal:
                    s = cl[4] + r * cl[5]
            else:
                st = exact(alpha)
                y_e, k4, k5, J, U_f, G_f, s = st.y_e, st.k4, st.k5, st.J_f, st.U_f, st.G_f, st.s
            if internal:
                F_d = damper_force(s - s0, k5 * w, temperature_c)
                k_c = k_c_of_t(t)
            v_e = k4 * w
            F_s = k_h * (y_h - y_e - l_h) + c_h * (v_h - v_e)
            pen = y_h - y_c0 if dy_c is None else y_h - y_c0 - dy_c(t)
            F_head = -F_s - W_h + F_aero
            if pen > 0.0:
                F_head -= k_c * pen
            if F_ext is not None:
                F_head += F_ext(t)
            lam = lam0 if constant_level else level(t)
            Q = lam * (G_f + k4 * F_up) - G_f + k4 * F_s - k5 * F_d
            d = y_stop - y_e
            if d > 0.0:
                F_st = k_stop * d - c_stop * v_e
                if F_st > 0.0:
                    Q += k4 * F_st
            if M_fric > 0.0:
                Q -= M_fric * tanh(w / w_fric)
            return (w, (Q - U_f * w * w) / J, v_h, F_head / m_h)

        return rhs

    def _make_out(self) -> Callable[..., tuple]:
        """Closure building the output row of :class:`~panto_ros.sim.stepper.Sample`.

        ``out(t, y, dy, F_d, k_c, pr)`` takes ``pr = out.probe(alpha)``, the kinematic
        quantities (y_e, k4, s, k5, dk4/dalpha) at the state's alpha, which the stepper computes
        once per step and also uses for the damper kinematics of the next step.
        """
        y_c0, dy_c = self.y_c, self.dy_c
        tab = self._table
        lookup, dk4 = self.lookup, self.dk4
        if tab is not None:
            cells, cell, a0, inv_da, n_last = tab.cells, tab.cell, tab.a0, tab.inv_da, tab.n - 1

        def probe(alpha: float) -> tuple:
            if tab is not None:
                u = (alpha - a0) * inv_da
                i = int(u)
                if u >= 0.0 and i < n_last:
                    cl = cells[i] or cell(i)
                    r = u - i
                    return (cl[0] + r * cl[1], cl[2] + r * cl[3], cl[4] + r * cl[5],
                            cl[6] + r * cl[7], cl[14] + r * cl[15])
            y_e, k4, s, k5 = lookup(alpha)[:4]
            return (y_e, k4, s, k5, dk4(alpha))

        def out(t: float, y: State, dy: State, F_d: float, k_c: float, pr: tuple) -> tuple:
            alpha, w, y_h, v_h = y
            y_e, k4, s, k5, d4 = pr
            pen = y_h - y_c0 if dy_c is None else y_h - y_c0 - dy_c(t)
            F_c = k_c * pen if pen > 0.0 else 0.0
            return (t, alpha, w, dy[1], y_e, k4 * w, k4 * dy[1] + d4 * w * w, y_h, v_h, dy[3],
                    F_c, F_d, k_c, s, k5 * w)

        out.probe = probe  # type: ignore[attr-defined]
        return out

    def dk4(self, alpha: float) -> float:
        """dk4/dalpha [m/rad^2]."""
        if self._table is not None:
            return self._table.dk4(alpha)
        return -self.kin.eval(alpha).k10

    def contact_force(self, t: float, y_h: float, k_c: float) -> float:
        """F_c [N] of Eq. 22."""
        pen = y_h - self.wire_height(t)
        return k_c * pen if pen > 0.0 else 0.0

    def damper_kinematics(self, y: State) -> tuple[float, float]:
        """Damper length s [m] and rate s_dot = k5 alpha_dot [m/s] (Eqs. 10, 43)."""
        _, _, s, k5, _, _, _ = self.lookup(y[0])
        return s, k5 * y[1]

    def energy(self, y: State) -> dict[str, float]:
        """Kinetic and potential energies [J] of links and head (for checks and reports)."""
        alpha, w, y_h, v_h = y
        st = self.kin.eval(alpha)
        T_f = 0.5 * st.J_f * w * w
        U_f = self.kin.potential(alpha)
        T_h = 0.5 * self.m_h * v_h * v_h
        U_h = self.W_h * y_h
        stretch = y_h - st.y_e - self.l_h
        U_s = 0.5 * self.k_h * stretch * stretch
        return {'T_frame': T_f, 'U_frame': U_f, 'T_head': T_h, 'U_head': U_h, 'U_susp': U_s}

    # -- equilibria -------------------------------------------------------------------------
    def head_offset(self, F_c: float) -> float:
        """Static y_h - y_e [m] with contact force F_c [N] (Eq. 21 at rest)."""
        return self.l_h - (F_c + self.W_h) / self.k_h

    def equilibrium_in_contact(self, y_h: float) -> State:
        """State at rest with the collector at y_h and F_c = F_u (ideal uplift)."""
        y_e = y_h - self.head_offset(self.F_u)
        return (self.kin.alpha_of_ye(y_e), 0.0, y_h, 0.0)

    def equilibrium_on_stop(self) -> State:
        """State at rest on the base stop with no uplift (the folded pantograph)."""
        # frame weight at E balanced by the stop: G_f + k4 W_h(through the suspension) = k4 F_st
        y_e = self.y_stop
        for _ in range(50):
            alpha = self.kin.alpha_of_ye(y_e)
            st = self.kin.eval(alpha)
            F_st = st.G_f / st.k4 + self.W_h
            y_new = self.y_stop - F_st / self.k_stop
            if abs(y_new - y_e) < 1e-12:
                break
            y_e = y_new
        alpha = self.kin.alpha_of_ye(y_e)
        return (alpha, 0.0, y_e + self.head_offset(0.0), 0.0)
