"""Kinematics of the four-bar framework and the damper (Eqs. 1-4, 9, 10, 17-20).

Sketch (x forward, y up, heights from the base frame)::

                         E (joint to the head)
                        /
                upper arm l4 (direction theta1 - beta)
                      /
           D ------ C   (elbow; lever C->D of length l2 at angle theta1)
            \\      /
   pull rod  \\    / lower arm l3 at angle alpha
        l1    \\  /
               \\O------ damper crank l at alpha + gamma; damper from (-x_d, -y_d) to it
                A  (pull-rod ground hinge at (l0, -h0) from O)

Loop closure: ``l3 e(alpha) + l2 e(theta1) = r_A + l1 e(theta2)`` with ``e(t) = (cos t, sin t)``
and ``r_A = (l0, -h0)``.  Differentiating it once and twice gives k6 = dtheta2/dalpha,
k7 = dtheta1/dalpha (Eq. 17) and k8, k9 (Eq. 18) as solutions of 2x2 linear systems, so every
coefficient is analytic.

Departures from the printed equations (derived from the loop, then checked by tests):

* Eq. 1 has two roots (the two assemblies of the four-bar).  The physical one -- joint E on a
  near-vertical line behind O, D on the right of the line A->C -- is the printed ``+`` root for
  this geometry; the ``-`` root is the mirrored assembly.  ``test_kinematics`` checks both
  against the loop so a geometry change that flips the branch is caught.
* Eq. 3 measures theta1 from the horizontal with the lever pointing from D to C; here theta1 is
  the ordinary angle of C->D, so the upper arm lies along ``theta1 - beta`` as in Eq. 4.
* Eq. 4 measures y_e from the level of A; here heights are from the base frame: y_e = y_O + ...
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

from panto_ros.errors import ModelError
from panto_ros.model.params import G, PantographParams


class KinState(NamedTuple):
    """Every kinematic quantity at one lower-arm angle alpha [rad].

    Angles [rad]; y_e, s [m]; k4 = dy_e/dalpha [m/rad]; k5 = ds/dalpha [m/rad];
    k6 = dtheta2/dalpha, k7 = dtheta1/dalpha [-]; k8, k9 their derivatives [1/rad];
    k10 = -dk4/dalpha [m/rad^2]; dk5 = d2s/dalpha2 [m/rad^2]; x_e [m] horizontal position of E.
    J_f [kg m^2] (Eq. 12), U_f = dJ_f/dalpha / 2 [kg m^2/rad] (Eq. 13) and
    G_f = dU/dalpha [N m] the gravity moment of the links (first three terms of Eq. 15).
    """

    alpha: float
    theta2: float
    theta1: float
    x_e: float
    y_e: float
    s: float
    k4: float
    k5: float
    k6: float
    k7: float
    k8: float
    k9: float
    k10: float
    dk5: float
    J_f: float
    U_f: float
    G_f: float


class _NumpyFunctions:
    """The functions of :mod:`math` that :meth:`Kinematics._eval` uses, from numpy (for arrays)."""

    def __getattr__(self, name: str) -> Any:
        import numpy as np
        f = getattr(np, {'atan2': 'arctan2'}.get(name, name))
        setattr(self, name, f)
        return f


_NUMPY = _NumpyFunctions()


def _first(cond: Any) -> Any:
    """None if ``cond`` (a bool or a bool array) holds nowhere, else where it first holds
    (True for a bool, an index for an array)."""
    if isinstance(cond, bool):
        return True if cond else None
    if not cond.any():
        return None
    return int(cond.argmax()) if cond.ndim == 1 else True


def _pick(alpha: Any, where: Any) -> float:
    return float(alpha if where is True else alpha[where])


class Kinematics:
    """Exact evaluation of the framework kinematics and its mass properties.

    Parameters
    ----------
    params : PantographParams
    """

    def __init__(self, params: PantographParams) -> None:
        g, m, d = params.geometry, params.masses, params.mounting
        self.params = params
        self.y_O, self.l0, self.h0 = g.y_O, g.l0, g.h0
        self.l1, self.l2, self.l3, self.l4, self.beta = g.l1, g.l2, g.l3, g.l4, g.beta
        self.m, self.mount = m, d

    # -- closure -------------------------------------------------------------------------------
    def closure_problem(self, alpha: float) -> str:
        """Return '' if the four-bar closes at alpha, else the reason it does not."""
        cx, cy = self.l3 * math.cos(alpha), self.l3 * math.sin(alpha)
        wx, wy = cx - self.l0, cy + self.h0
        dist = math.hypot(wx, wy)
        if dist > self.l1 + self.l2:
            return f'elbow {dist:.4f} m from the pull-rod hinge, beyond l1 + l2'
        if dist < abs(self.l1 - self.l2):
            return f'elbow {dist:.4f} m from the pull-rod hinge, inside |l1 - l2|'
        return ''

    def _dpoint(self, alpha: Any, xp: Any = math) -> tuple[Any, Any, Any, Any]:
        """Elbow C and lever end D on the physical branch; returns (cx, cy, dx, dy) [m].

        ``xp``: the functions (cos, sin, sqrt, atan2, hypot) -- :mod:`math` for a float alpha,
        :data:`_NUMPY` for an array of angles (:meth:`eval_arrays`)."""
        ca, sa = xp.cos(alpha), xp.sin(alpha)
        cx, cy = self.l3 * ca, self.l3 * sa
        ax, ay = self.l0, -self.h0
        wx, wy = cx - ax, cy - ay
        dist2 = wx * wx + wy * wy
        dist = xp.sqrt(dist2)
        a = (self.l1 * self.l1 - self.l2 * self.l2 + dist2) / (2.0 * dist)
        h2 = self.l1 * self.l1 - a * a
        if _first(h2 < 0.0) is not None:
            bad = _pick(alpha, _first(h2 < 0.0))
            raise ModelError(f'four-bar does not close at alpha = {math.degrees(bad):.3f} deg')
        h = xp.sqrt(h2)
        ux, uy = wx / dist, wy / dist
        # physical branch: D to the right of A->C (the '-' root of Eq. 1)
        dx = ax + a * ux + h * uy
        dy = ay + a * uy - h * ux
        return cx, cy, dx, dy

    def theta2_eq1(self, alpha: float, sign: float = 1.0) -> float:
        """theta2 by the paper's Eq. 1-2 (half-angle form) with the chosen root sign."""
        l0, h0, l1, l2, l3 = self.l0, self.h0, self.l1, self.l2, self.l3
        k1 = (l2 ** 2 - l1 ** 2 - l3 ** 2 - h0 ** 2 - l0 ** 2
              + 2 * l0 * l3 * math.cos(alpha) - 2 * h0 * l3 * math.sin(alpha))
        k2 = -2 * l1 * l3 * math.sin(alpha) - 2 * h0 * l1
        k3 = -2 * l1 * l3 * math.cos(alpha) + 2 * l0 * l1
        # Eq. 2 expands |A + l1 e(theta2) - C|^2 = l2^2 into k3 cos + k2 sin = k1.
        disc = -k1 ** 2 + k2 ** 2 + k3 ** 2
        return 2.0 * math.atan((k2 + sign * math.sqrt(disc)) / (k1 + k3))

    # -- the full evaluation -------------------------------------------------------------------
    def eval(self, alpha: float) -> KinState:
        """All kinematic quantities at alpha [rad]."""
        return KinState(*self._eval(alpha, math))

    def eval_arrays(self, alpha: Any) -> KinState:
        """:meth:`eval` for an array of angles [rad]: a KinState of arrays (numpy's cos, sin,
        atan2 and sqrt, so within a few ulp of :meth:`eval`; used to build the table)."""
        import numpy as np
        return KinState(*self._eval(np.asarray(alpha, dtype=float), _NUMPY))

    def _eval(self, alpha: Any, xp: Any) -> tuple:
        l1, l2, l3, l4, beta = self.l1, self.l2, self.l3, self.l4, self.beta
        cx, cy, dx, dy = self._dpoint(alpha, xp)
        ax, ay = self.l0, -self.h0
        theta2 = xp.atan2(dy - ay, dx - ax)
        theta1 = xp.atan2(dy - cy, dx - cx)
        ca, sa = xp.cos(alpha), xp.sin(alpha)
        c1, s1 = xp.cos(theta1), xp.sin(theta1)
        c2, s2 = xp.cos(theta2), xp.sin(theta2)
        # First derivative of the loop: l3 e'(a) + l2 e'(t1) k7 = l1 e'(t2) k6, e'(t) = (-sin, cos)
        #   -l3 sa - l2 s1 k7 + l1 s2 k6 = 0 ;  l3 ca + l2 c1 k7 - l1 c2 k6 = 0
        det = l2 * l1 * (s1 * c2 - c1 * s2)  # = l1 l2 sin(theta1 - theta2)
        if _first(abs(det) < 1e-12) is not None:
            bad = _pick(alpha, _first(abs(det) < 1e-12))
            raise ModelError(f'four-bar singular (dead point) at alpha = {math.degrees(bad):.3f} deg')
        # Solve [ l1 s2  -l2 s1 ] [k6]   [ l3 sa ]
        #       [ -l1 c2  l2 c1 ] [k7] = [ -l3 ca ]
        a11, a12, a21, a22 = l1 * s2, -l2 * s1, -l1 * c2, l2 * c1
        dm = a11 * a22 - a12 * a21
        b1, b2 = l3 * sa, -l3 * ca
        k6 = (b1 * a22 - a12 * b2) / dm
        k7 = (a11 * b2 - a21 * b1) / dm
        # Second derivative: l3 e''(a) + l2 (e''(t1) k7^2 + e'(t1) k9) = l1 (e''(t2) k6^2 + e'(t2) k8)
        # with e'' = -e:  x: -l3 ca - l2 c1 k7^2 - l2 s1 k9 = -l1 c2 k6^2 - l1 s2 k8
        #                 y: -l3 sa - l2 s1 k7^2 + l2 c1 k9 = -l1 s2 k6^2 + l1 c2 k8
        # Unknowns (k8, k9): same matrix as above.
        r1 = -l3 * ca - l2 * c1 * k7 * k7 + l1 * c2 * k6 * k6   # = -l1 s2 k8 + l2 s1 k9
        r2 = -l3 * sa - l2 * s1 * k7 * k7 + l1 * s2 * k6 * k6   # =  l1 c2 k8 - l2 c1 k9
        # multiply by -1 to reuse [a11 a12; a21 a22]
        b1, b2 = -r1, -r2
        k8 = (b1 * a22 - a12 * b2) / dm
        k9 = (a11 * b2 - a21 * b1) / dm
        phi = theta1 - beta                 # direction of the upper arm C->E
        cp, sp = xp.cos(phi), xp.sin(phi)
        x_e = l3 * ca + l4 * cp
        y_e = self.y_O + l3 * sa + l4 * sp
        k4 = l3 * ca + l4 * cp * k7
        dk4 = -l3 * sa - l4 * sp * k7 * k7 + l4 * cp * k9
        # damper, Eq. 10
        md = self.mount
        ag = alpha + md.gamma
        px, py = md.x_d + md.l * xp.cos(ag), md.y_d + md.l * xp.sin(ag)
        s = xp.hypot(px, py)
        dpx, dpy = -md.l * xp.sin(ag), md.l * xp.cos(ag)
        k5 = (px * dpx + py * dpy) / s
        # d/da (p.dp) = dp.dp + p.ddp, ddp = -(l cos, l sin) = -(p - (x_d, y_d))
        pdd = -(px * (px - md.x_d) + py * (py - md.y_d))
        dk5 = (dpx * dpx + dpy * dpy + pdd - k5 * k5) / s
        # mass properties (Eqs. 12, 13 re-derived, see framework.py)
        m = self.m
        psi = alpha - phi                   # angle between lower and upper arm directions
        cpsi, spsi = xp.cos(psi), xp.sin(psi)
        J_f = (m.J1 * k6 * k6 + m.J3 + m.J4 * k7 * k7
               + m.m4 * (l3 * l3 + m.l_m4 * m.l_m4 * k7 * k7 + 2.0 * l3 * m.l_m4 * k7 * cpsi))
        dpsi = 1.0 - k7
        U_f = (m.J1 * k6 * k8 + m.J4 * k7 * k9
               + m.m4 * (m.l_m4 * m.l_m4 * k7 * k9
                         + l3 * m.l_m4 * (k9 * cpsi - k7 * spsi * dpsi)))
        # gravity moment dU/dalpha of the links (U of Eq. 7 with heights from the base frame)
        G_f = G * (m.m1 * m.l_m1 * c2 * k6 + m.m3 * m.l_m3 * ca
                   + m.m4 * (l3 * ca + m.l_m4 * cp * k7))
        return (alpha, theta2, theta1, x_e, y_e, s, k4, k5, k6, k7, k8, k9, -dk4, dk5, J_f, U_f, G_f)

    def potential(self, alpha: float) -> float:
        """Potential energy U of the links [J] (Eq. 7), zero at the base-frame level."""
        m = self.m
        cx, cy, dx, dy = self._dpoint(alpha)
        ax, ay = self.l0, -self.h0
        theta2 = math.atan2(dy - ay, dx - ax)
        theta1 = math.atan2(dy - cy, dx - cx)
        phi = theta1 - self.beta
        y1 = self.y_O + ay + m.l_m1 * math.sin(theta2)
        y3 = self.y_O + m.l_m3 * math.sin(alpha)
        y4 = self.y_O + self.l3 * math.sin(alpha) + m.l_m4 * math.sin(phi)
        return G * (m.m1 * y1 + m.m3 * y3 + m.m4 * y4)

    def positions(self, alpha: float) -> dict[str, tuple[float, float]]:
        """Joint positions O, A, C, D, E [m] (for loop-closure checks and figures)."""
        cx, cy, dx, dy = self._dpoint(alpha)
        st = self.eval(alpha)
        yo = self.y_O
        return {'O': (0.0, yo), 'A': (self.l0, yo - self.h0), 'C': (cx, cy + yo),
                'D': (dx, dy + yo), 'E': (st.x_e, st.y_e)}

    def alpha_of_ye(self, y_e: float) -> float:
        """Invert y_e(alpha) on the working range (Newton with bisection safeguard)."""
        g = self.params.geometry
        lo, hi = g.alpha_min, g.alpha_max
        f_lo, f_hi = self.eval(lo).y_e - y_e, self.eval(hi).y_e - y_e
        if f_lo * f_hi > 0:
            raise ModelError(f'y_e = {y_e} m is outside the working range '
                             f'[{f_lo + y_e:.4f}, {f_hi + y_e:.4f}] m')
        a = 0.5 * (lo + hi)
        for _ in range(100):
            st = self.eval(a)
            f = st.y_e - y_e
            if abs(f) < 1e-13:
                break
            if f > 0:
                hi = a
            else:
                lo = a
            step = a - f / st.k4
            a = step if lo < step < hi else 0.5 * (lo + hi)
        return a


CELL_BLOCK = 256
"""Cells of :class:`KinematicsTable` converted to Python floats at a time (chosen: a block is
about 0.05 ms of work; an operating run touches a few blocks)."""
_INTERLEAVE = [0, 8, 1, 9, 2, 10, 3, 11, 4, 12, 5, 13, 6, 14, 7, 15]
"""Row order of a cell: (y_e, dy_e, k4, dk4, ...) from the arrays' (values, increments)."""


class KinematicsTable:
    """Dense table of the quantities the 1 kHz stepper needs, linearly interpolated in alpha.

    The exact :class:`Kinematics` costs about 10 us per call in CPython; the stepper calls it
    three times per step.  This table (default 40 001 points over the working range) keeps the
    interpolation error below 1e-8 of each quantity's range (checked in ``test_kinematics``) at
    about 1 us.
    Quantities per row: y_e, k4, s, k5, J_f, U_f, G_f and dk4/dalpha.
    """

    def __init__(self, kin: Kinematics, n: int = 40001) -> None:
        g = kin.params.geometry
        self.a0, self.a1 = g.alpha_min, g.alpha_max
        self.n = n
        self.da = (self.a1 - self.a0) / (n - 1)
        self.inv_da = 1.0 / self.da
        import numpy as np
        # all nodes at once (Kinematics.eval_arrays: 40 001 scalar evaluations took ~0.5 s of
        # every `panto run`); the node angles are a0 + i da as before
        st = kin.eval_arrays(self.a0 + np.arange(n) * self.da)
        V = np.stack([st.y_e, st.k4, st.s, st.k5, st.J_f, st.U_f, st.G_f, -st.k10])   # (8, n)
        # value and increment per cell: q(a) = v + w dv
        self._arrays = np.ascontiguousarray(np.concatenate([V[:, :-1], V[:, 1:] - V[:, :-1]]))
        self.cells: list = [None] * (n - 1)
        """Per cell (y_e, dy_e, k4, dk4, s, ds, k5, dk5, J_f, dJ_f, U_f, dU_f, G_f, dG_f, dk4/dalpha,
        its increment): the scalar look-ups' rows (lists of floats), or None until :meth:`cell`
        converts its block.  Converting all 40 000 rows to Python floats took 0.07-0.1 s of every
        ``panto run`` (issue 16); a run visits a few hundred cells, so blocks are converted on
        first use.  A reader does ``c = cells[i]`` and, if that is None, ``c = table.cell(i)``."""
        self.kin = kin

    def cell(self, i: int) -> list:
        """The row of cell ``i`` (see :attr:`cells`), converting its block of
        :data:`CELL_BLOCK` cells to Python floats on first use."""
        j0 = (i // CELL_BLOCK) * CELL_BLOCK
        j1 = min(j0 + CELL_BLOCK, self.n - 1)
        # rows of (cells, 16), reordered from (values 0-7, increments 8-15) to value, increment
        self.cells[j0:j1] = self._arrays[_INTERLEAVE, j0:j1].T.tolist()
        return self.cells[i]

    def lookup(self, alpha: float) -> tuple[float, float, float, float, float, float, float]:
        """(y_e, k4, s, k5, J_f, U_f, G_f) at alpha; outside the table, exact evaluation."""
        u = (alpha - self.a0) * self.inv_da
        i = int(u)
        if u < 0.0 or i >= self.n - 1:
            st = self.kin.eval(alpha)
            return st.y_e, st.k4, st.s, st.k5, st.J_f, st.U_f, st.G_f
        w = u - i
        c = self.cells[i] or self.cell(i)
        return (c[0] + w * c[1], c[2] + w * c[3], c[4] + w * c[5], c[6] + w * c[7],
                c[8] + w * c[9], c[10] + w * c[11], c[12] + w * c[13])

    def arrays(self) -> Any:
        """The cells as one numpy array of shape (16, n - 1), built once: rows 0-7 the values
        (y_e, k4, s, k5, J_f, U_f, G_f, dk4/dalpha) at the cell starts, rows 8-15 their
        increments over the cell -- the same numbers as :attr:`cells`, for the batch stepper
        (:mod:`panto_ros.sim.batch`), which interpolates ``v + r dv`` for many angles at once."""
        return self._arrays

    def dk4(self, alpha: float) -> float:
        """dk4/dalpha = -k10 [m/rad^2] (Eq. 20), for the acceleration of E."""
        u = (alpha - self.a0) * self.inv_da
        i = int(u)
        if u < 0.0 or i >= self.n - 1:
            return -self.kin.eval(alpha).k10
        c = self.cells[i] or self.cell(i)
        return c[14] + (u - i) * c[15]


_TABLES: dict[tuple, KinematicsTable] = {}
_TABLES_MAX = 8


def shared_table(kin: Kinematics, n: int = 40001) -> KinematicsTable:
    """The :class:`KinematicsTable` for this geometry, mass set and mounting, built once.

    Building a table costs about 0.4 s (n exact evaluations), more than a 20 s run; every model
    with the same kinematic parameters (all damper cases, speeds and scenarios) shares one.
    """
    p = kin.params
    key = (p.geometry, p.masses, p.mounting, n)
    table = _TABLES.get(key)
    if table is None:
        if len(_TABLES) >= _TABLES_MAX:
            _TABLES.pop(next(iter(_TABLES)))
        table = _TABLES[key] = KinematicsTable(kin, n)
    return table
