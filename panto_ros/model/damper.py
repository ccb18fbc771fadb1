"""Hydraulic damper models F_d(x, xdot) (Eqs. 24-43).

Conventions (Eq. 43): ``x = s - s0`` is the stroke from mid-stroke [m], extension positive;
``xdot`` [m/s]; the force F_d [N] is a *tension*: extension gives F_d > 0, compression F_d < 0.
Lowering the pantograph extends the damper, raising compresses it (ds/dalpha < 0).

Models, selected by name (``DAMPERS``) or given as a class:

``linear``
    The single-parameter baseline of earlier studies, F = C_lin xdot.
``simplified``
    Eqs. 41-42: C0 xdot in early extension (a-b); in the shielding zone (b-c-d) the orifice law
    ``bcd_level * k11 (1 + A_f^2 / A_n^2) xdot^2`` with A_n falling from A_6 to A_0 as the
    rod orifices are covered (Eq. 42); in compression the relief-valve level F_const.
``full``
    Eqs. 24-40: the orifice law in the whole extension stroke (A_6 = every orifice open in a-b)
    and the shim-stack law F = -k13 |xdot|^(2/3) (Eq. 39) in compression.

**Orifice covering** (``damper.covering``).  ``circular`` (default): each rod orifice is a
circle of diameter d1 that the guide-seat edge passes; while the edge is inside it the open
area is the circle minus a circular segment (:func:`covered_fraction`), so the orifice closes
over d1 of stroke.  Each orifice is half covered at the printed stage bound of Eq. 42
(:func:`stage_bounds`), so outside bands of width d1 around the bounds the area is exactly the
printed A_n and the printed law is the limit d1 -> 0.  The handover from the a-b law to the
orifice law happens while the first orifice closes: ``F = (1 - w) F_ab + w F_orifice`` with
w the covered share of that orifice.  F_d is then continuous in stroke (and in time).
``step`` is Eq. 42 as printed: every orifice closes at once at its bound, F_d jumps there.

**Compression law** (``damper.compression_law``, transition velocity ``damper.compression_v_t``
= v_t [m/s]): ``tanh`` (default) ``F = -F_const tanh(|xdot| / v_t)``, ``min``
``-F_const min(1, |xdot| / v_t)``, ``tanh_c0`` the earlier law ``-F_const tanh(C0 |xdot| /
F_const)`` (transition F_const / C0 per case: below it the law is C0 |xdot| and F_const has no
effect), or ``constant`` ``-F_const`` for every xdot < 0 as printed.  Taken as printed, Case 1's
F_const reflected to the head exceeds the 70 N uplift and the pantograph cannot hold contact
(parameters.md §6); a law that is viscous at low speed and saturates at F_const -- as Eq. 39 also
vanishes at xdot = 0 -- restores the paper's behaviour.  With a case-independent v_t the
low-speed compression damping is F_const / v_t, so F_const acts in operation as the paper says.

How ``simplified`` and ``full`` relate (checked in ``test_damper``):

* b-c-d: both use Eq. 31 with the same k11 and A_n(x): identical (to rounding).
* a-b: ``damper.full_ab`` = ``eq31`` (default): Eq. 31 with A_6, the full model's own physics,
  ``K_ab = bcd_level k11 (1 + A_f^2 / A_6^2)``; it equals C0 xdot at xdot = C0 / K_ab
  (:func:`ab_crossover_velocity`) and is reported against the simplified law per regime by
  ``panto damper-test``.  ``fit``: the scale whose least-squares line through the origin over
  0 <= xdot <= v_ref has slope C0 (RMS difference 11.2 % of the peak force over that range only).
* compression: Eq. 39 with k13 chosen so that it equals F_const at |xdot| = v_ref
  (``k13_ratio`` = 1); it changes by the factor 2^(2/3) = 1.59 when the speed doubles ("speed
  weakly affects the damping force").

The law functions (:func:`covered_fraction`, :func:`inflow_area`, :func:`zone_weight`,
:func:`orifice_coefficient`, :func:`compression_force`, :func:`simplified_force`,
:func:`full_force`) take numpy arrays (or scalars) and broadcast; C0, F_const and bcd_level may be
arrays too (one value per element, for a batch of cases).  The model classes call them.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, NamedTuple

import numpy as np

from panto_ros.errors import ParameterError, ScenarioError
from panto_ros.model.params import COVERINGS, DamperCase, DamperParams, PantographParams  # noqa: F401


def orifice_areas(p: DamperParams) -> tuple[float, float, list[float]]:
    """Piston area A_x (Eq. 26), outflow area A_f (Eq. 26) and inflow areas A_0..A_6 (Eq. 27) [m^2]."""
    A_x = math.pi / 4.0 * (p.D ** 2 - p.d ** 2)
    A_f = math.pi / 4.0 * (2.0 * p.d2 ** 2 + 2.0 * p.d3 ** 2 + p.d4 ** 2)
    A_n = [math.pi / 4.0 * (p.d0 ** 2 + n * p.d1 ** 2) for n in range(7)]
    return A_x, A_f, A_n


def k11_of(p: DamperParams) -> float:
    """k11 = rho A_x^3 / (2 Cd1^2 A_f^2) [N s^2/m^2] (Eq. 30)."""
    A_x, A_f, _ = orifice_areas(p)
    return p.rho * A_x ** 3 / (2.0 * p.Cd1 ** 2 * A_f ** 2)


def stage_bounds(p: DamperParams) -> list[float]:
    """Stroke x [m] at which the rod orifices are covered one after the other (Eq. 42).

    Returns six values b0..b5: in [b_i, b_(i+1)) the open inflow area is A_(5-i); from b5 to the
    end of the stroke only A_0 (the constant orifice) is open.  With the ``circular`` covering
    orifice i+1 is half covered at b_i and closes over [b_i - d1/2, b_i + d1/2].
    """
    z0 = p.s_a / 2.0 - p.s1
    return [z0, z0 + p.ds1, z0 + p.ds2, z0 + p.ds1 + p.ds2, z0 + 2.0 * p.ds2,
            z0 + p.ds1 + 2.0 * p.ds2]


class OrificeTable(NamedTuple):
    """Constants of the orifice laws of one parameter set (:func:`orifice_table`)."""

    A_f: float          # outflow area [m^2] (Eq. 26)
    A_0: float          # constant orifice d0 [m^2]
    a_1: float          # one rod orifice d1 [m^2]
    k11: float          # [N s^2/m^2] (Eq. 30)
    bounds: tuple       # stage bounds b0..b5 [m] (Eq. 42), floats
    d1: float           # rod orifice diameter [m]
    covering: str       # 'circular' | 'step'
    law: str            # compression law name
    v_t: float          # compression transition velocity [m/s]
    v_ref: float        # [m/s] reference speed of the full model's fits
    k13_ratio: float    # Eq. 39 scale against F_const at v_ref
    full_ab: str        # 'eq31' | 'fit'


def orifice_table(p: DamperParams) -> OrificeTable:
    """The constants the law functions need, computed once per parameter set."""
    _, A_f, A_n = orifice_areas(p)
    return OrificeTable(A_f, A_n[0], math.pi / 4.0 * p.d1 ** 2, k11_of(p),
                        tuple(float(b) for b in stage_bounds(p)), p.d1, p.covering,
                        p.compression_law, p.compression_v_t, p.v_ref, p.k13_ratio, p.full_ab)


# -- array law functions (broadcast; scalars work) ---------------------------------------------
def covered_fraction(u: Any, d: float) -> np.ndarray:
    """Covered share [0..1] of a circular orifice of diameter d [m] whose covering edge has
    travelled u [m] into it (u <= 0: open, u >= d: closed).

    The covered part is a circular segment of height h = clip(u, 0, d):
    ``A_seg = r^2 acos(1 - h/r) - (r - h) sqrt(2 r h - h^2)``, r = d/2; returned as A_seg / (pi r^2).
    """
    r = 0.5 * d
    c = 1.0 - np.clip(u, 0.0, d) / r
    return (np.arccos(c) - c * np.sqrt(np.maximum(1.0 - c * c, 0.0))) / math.pi


def covered_orifices(x: Any, t: OrificeTable) -> np.ndarray:
    """Covered share of each of the six rod orifices at stroke x [m]: shape ``x.shape + (6,)``."""
    xx = np.asarray(x, dtype=float)[..., None]
    b = np.asarray(t.bounds, dtype=float)
    if t.covering == 'step':
        return (xx >= b).astype(float)
    return covered_fraction(xx - (b - 0.5 * t.d1), t.d1)


def inflow_area(x: Any, t: OrificeTable) -> np.ndarray:
    """Open inflow area A(x) [m^2]: A_0 plus the uncovered parts of the rod orifices (Eq. 27)."""
    return t.A_0 + t.a_1 * (6.0 - covered_orifices(x, t).sum(axis=-1))


def zone_weight(x: Any, t: OrificeTable) -> np.ndarray:
    """Weight w(x) [0..1] of the orifice law against the a-b law: the covered share of the first
    rod orifice (0 in a-b, 1 once the first orifice is closed; a step at b0 for ``step``)."""
    return covered_orifices(x, t)[..., 0]


def _zone(x: Any, t: OrificeTable) -> tuple[np.ndarray, np.ndarray]:
    """(w(x), k11 (1 + A_f^2 / A(x)^2)) in one pass."""
    cov = covered_orifices(x, t)
    A = t.A_0 + t.a_1 * (6.0 - cov.sum(axis=-1))
    return cov[..., 0], t.k11 * (1.0 + t.A_f ** 2 / (A * A))


def orifice_coefficient(x: Any, t: OrificeTable, bcd_level: Any = 1.0) -> np.ndarray:
    """K(x) = bcd_level k11 (1 + A_f^2 / A(x)^2) [N s^2/m^2] of Eqs. 31/42."""
    return bcd_level * _zone(x, t)[1]


def ab_coefficient(t: OrificeTable, C0: Any, bcd_level: Any) -> Any:
    """K_ab [N s^2/m^2] of the full model in a-b: Eq. 31 with A_6 (``eq31``), or the
    least-squares fit of C0 over 0..v_ref (``fit``: 4 C0 / (3 v_ref))."""
    if t.full_ab == 'fit':
        return 4.0 * C0 / (3.0 * t.v_ref)
    A6 = t.A_0 + 6.0 * t.a_1
    return bcd_level * t.k11 * (1.0 + t.A_f ** 2 / (A6 * A6))


def ab_crossover_velocity(t: OrificeTable, C0: Any, bcd_level: Any) -> Any:
    """Speed [m/s] at which the full model's a-b law K_ab v^2 equals the simplified C0 v."""
    return C0 / ab_coefficient(t, C0, bcd_level)


def compression_force(xdot: Any, F_const: Any, v_t: Any, law: str = 'tanh', C0: Any = None
                      ) -> np.ndarray:
    """Compression force [N] (negative; 0 for xdot >= 0 except ``constant``) of the simplified model.

    ``tanh``: -F_const tanh(u / v_t); ``min``: -F_const min(1, u / v_t); ``tanh_c0``:
    -F_const tanh(C0 u / F_const); ``constant``: -F_const (printed Eq. 41); u = max(-xdot, 0).
    """
    u = np.maximum(-np.asarray(xdot, dtype=float), 0.0)
    if law == 'tanh':
        return -F_const * np.tanh(u / v_t)
    if law == 'min':
        return -F_const * np.minimum(1.0, u / v_t)
    if law == 'tanh_c0':
        return -F_const * np.tanh(C0 * u / F_const)
    return -F_const * np.ones_like(u)


def compression_slope(xdot: Any, F_const: Any, v_t: Any, law: str = 'tanh', C0: Any = None
                      ) -> np.ndarray:
    """dF/dxdot [N s/m] of :func:`compression_force` (for xdot < 0)."""
    u = np.maximum(-np.asarray(xdot, dtype=float), 0.0)
    if law == 'tanh':
        return F_const / v_t / np.cosh(u / v_t) ** 2
    if law == 'min':
        return np.where(u < v_t, F_const / v_t, 0.0) * np.ones_like(u)
    if law == 'tanh_c0':
        return C0 / np.cosh(C0 * u / F_const) ** 2
    return np.zeros_like(u)


def _before_zone(x: Any, t: OrificeTable) -> bool:
    """True if every stroke x is below the first rod orifice's edge (the a-b law alone: w = 0,
    so the zone terms are exactly 0 and need not be computed; False for NaN)."""
    return bool(np.max(x) < t.bounds[0] - (0.5 * t.d1 if t.covering == 'circular' else 0.0))


def simplified_force(x: Any, xdot: Any, t: OrificeTable, C0: Any, F_const: Any, bcd_level: Any,
                     v_t: Any = None) -> np.ndarray:
    """F_d [N] of Eqs. 41-42 with the covering of ``t`` (module docstring); v_t default t.v_t."""
    v = np.asarray(xdot, dtype=float)
    if _before_zone(x, t):
        f_ext = C0 * v
    else:
        w, Ku = _zone(x, t)
        f_ext = (1.0 - w) * C0 * v + w * bcd_level * Ku * v * v
    f_cmp = compression_force(v, F_const, t.v_t if v_t is None else v_t, t.law, C0)
    return np.where(v >= 0.0, f_ext, f_cmp)


def simplified_slope(x: Any, xdot: Any, t: OrificeTable, C0: Any, F_const: Any, bcd_level: Any,
                     v_t: Any = None) -> np.ndarray:
    """dF/dxdot [N s/m] of :func:`simplified_force`."""
    v = np.asarray(xdot, dtype=float)
    w, Ku = _zone(x, t)
    s_ext = (1.0 - w) * C0 + 2.0 * w * bcd_level * Ku * v
    s_cmp = compression_slope(v, F_const, t.v_t if v_t is None else v_t, t.law, C0)
    return np.where(v >= 0.0, s_ext, s_cmp)


def _full_ext_coefficient(x: Any, t: OrificeTable, K_ab: Any, bcd_level: Any) -> np.ndarray:
    """(1 - w) K_ab + w K(x): the a-b coefficient handed over to Eq. 31 with A(x) as the first
    orifice closes (with ``eq31`` both sides are Eq. 31; they differ only by the blend inside
    the first orifice's d1)."""
    w, Ku = _zone(x, t)
    return (1.0 - w) * K_ab + w * bcd_level * Ku


def _pow_2_3_libm(u: np.ndarray) -> np.ndarray:
    """u^(2/3) per element with CPython's float pow (libm): bit-identical to :func:`full_scalar`.
    numpy's vectorised power differs from libm in the last bit for about 5 % of elements."""
    return np.array([w ** (2.0 / 3.0) for w in u.ravel().tolist()]).reshape(u.shape)


def full_force(x: Any, xdot: Any, t: OrificeTable, K_ab: Any, k13: Any, bcd_level: Any,
               libm_pow: bool = False) -> np.ndarray:
    """F_d [N] of Eqs. 24-40: K(x) xdot^2 in extension (K_ab in a-b), -k13 |xdot|^(2/3) (Eq. 39).

    ``libm_pow``: evaluate |xdot|^(2/3) per element with CPython's pow (slower), so the result
    equals the scalar :meth:`FullDamper.force` to the last bit -- the batch stepper's need: the
    law's infinite slope at xdot = 0 turns a last-bit difference at rest into state differences
    of ~1e-7 relative within a second.
    """
    v = np.asarray(xdot, dtype=float)
    a = K_ab if _before_zone(x, t) else _full_ext_coefficient(x, t, K_ab, bcd_level)
    u = np.abs(np.minimum(v, 0.0))
    return np.where(v >= 0.0, a * v * v, -k13 * (_pow_2_3_libm(u) if libm_pow else u ** (2.0 / 3.0)))


def full_slope(x: Any, xdot: Any, t: OrificeTable, K_ab: Any, k13: Any, bcd_level: Any) -> np.ndarray:
    """dF/dxdot [N s/m] of :func:`full_force` (|xdot| floored at 1e-9 m/s in compression)."""
    v = np.asarray(xdot, dtype=float)
    a = _full_ext_coefficient(x, t, K_ab, bcd_level)
    return np.where(v >= 0.0, 2.0 * a * v,
                    (2.0 / 3.0) * k13 * np.maximum(np.abs(v), 1e-9) ** (-1.0 / 3.0))


# -- scalar laws (pure Python: the 1 kHz path; test_damper_geometry checks them against the arrays)
def zone_scalar(x: float, t: OrificeTable) -> tuple[float, float]:
    """(w(x), k11 (1 + A_f^2 / A(x)^2)) of :func:`_zone` for one float x."""
    d1 = t.d1
    covered = 0.0
    w = 0.0
    circular = t.covering == 'circular'
    for i, b in enumerate(t.bounds):
        if circular:
            u = x - b + 0.5 * d1
            if u <= 0.0:
                break
            if u >= d1:
                f = 1.0
            else:
                c = 1.0 - 2.0 * u / d1
                f = (math.acos(c) - c * math.sqrt(max(1.0 - c * c, 0.0))) / math.pi
        else:
            if x < b:
                break
            f = 1.0
        covered += f
        if i == 0:
            w = f
    A = t.A_0 + t.a_1 * (6.0 - covered)
    return w, t.k11 * (1.0 + t.A_f * t.A_f / (A * A))


def simplified_scalar(x: float, xdot: float, t: OrificeTable, C0: float, F_const: float,
                      bcd_level: float, v_t: float) -> tuple[float, float]:
    """(F [N], dF/dxdot [N s/m]) of :func:`simplified_force` for floats (v_t: the knee; for
    ``tanh_c0`` pass F_const / C0)."""
    if xdot >= 0.0:
        if x < t.bounds[0] - (0.5 * t.d1 if t.covering == 'circular' else 0.0):
            return C0 * xdot, C0                            # Eq. 41, first line (a-b)
        w, Ku = zone_scalar(x, t)                           # Eq. 42 with the covering
        K = w * bcd_level * Ku
        return (1.0 - w) * C0 * xdot + K * xdot * xdot, (1.0 - w) * C0 + 2.0 * K * xdot
    law = t.law
    u = -xdot
    if law == 'tanh' or law == 'tanh_c0':
        th = math.tanh(u / v_t)
        return -F_const * th, F_const / v_t * (1.0 - th * th)
    if law == 'min':
        return (-F_const * u / v_t, F_const / v_t) if u < v_t else (-F_const, 0.0)
    return -F_const, 0.0                                    # as printed


def full_scalar(x: float, xdot: float, t: OrificeTable, K_ab: float, k13: float,
                bcd_level: float) -> tuple[float, float]:
    """(F [N], dF/dxdot [N s/m]) of :func:`full_force` for floats."""
    if xdot >= 0.0:
        if x < t.bounds[0] - (0.5 * t.d1 if t.covering == 'circular' else 0.0):
            a = K_ab                                        # Eq. 31 with A_6
        else:
            w, Ku = zone_scalar(x, t)
            a = (1.0 - w) * K_ab + w * bcd_level * Ku
        return a * xdot * xdot, 2.0 * a * xdot
    u = -xdot                                               # Eq. 39
    return -k13 * u ** (2.0 / 3.0), (2.0 / 3.0) * k13 * max(u, 1e-9) ** (-1.0 / 3.0)


class DamperModel:
    """Base class of the damper models.

    Obligations of a subclass:

    1. set ``name``; implement :meth:`force` as a function of (x, xdot[, temperature_c]) only,
       or set ``stateful = True`` and implement :meth:`step` (state advanced once per call);
    2. keep :meth:`reset` able to restore the initial state;
    3. return a finite force in N, tension positive, for finite input.
    """

    name = 'base'
    stateful = False

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        """Damper force [N] at stroke x [m] and stroke rate xdot [m/s]."""
        raise NotImplementedError

    def step(self, t: float, x: float, xdot: float, temperature_c: float | None = None) -> float:
        """Advance one sample at time t [s] and return the force [N] (stateless: :meth:`force`)."""
        return self.force(x, xdot, temperature_c)

    def reset(self) -> None:
        """Restore the initial internal state (nothing for stateless models)."""

    def zone(self, x: float, xdot: float) -> str:
        """Working section of Fig. 5a: 'a-b', 'b-c-d' (extension) or 'd-e-a' (compression)."""
        return 'd-e-a' if xdot < 0.0 else 'a-b'

    def describe(self) -> dict[str, Any]:
        """Model name and parameters (JSON-friendly)."""
        return {'model': self.name}


class LinearDamper(DamperModel):
    """F = C_lin xdot: the single-parameter baseline (Pombo and Ambrosio, ref. [2])."""

    name = 'linear'

    def __init__(self, C_lin: float) -> None:
        self.C_lin = C_lin

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        return self.C_lin * xdot

    def describe(self) -> dict[str, Any]:
        return {'model': self.name, 'C_lin': self.C_lin}


class _OrificeDamper(DamperModel):
    """Shared shielding-zone machinery of ``simplified`` and ``full``."""

    def __init__(self, p: DamperParams, case: DamperCase) -> None:
        self.p = p
        self.C0 = case.C0
        self.F_const = case.F_const
        self.bcd_level = case.bcd_level
        self.table = orifice_table(p)
        A_x, A_f, A_n = orifice_areas(p)
        self.k11 = k11_of(p)
        self.bounds = stage_bounds(p)
        # K_n = bcd_level * k11 (1 + A_f^2/A_n^2) for n = 0..6 (the printed stage levels)
        self.K = [self.bcd_level * self.k11 * (1.0 + A_f ** 2 / a ** 2) for a in A_n]
        self.z0 = self.bounds[0]
        # below x_ab no orifice is touched (the a-b law alone)
        self.x_ab = self.z0 - (0.5 * p.d1 if p.covering == 'circular' else 0.0)

    def open_orifices(self, x: float) -> int:
        """n of Eq. 27: rod orifices less than half covered at stroke x (6 before the zone)."""
        b = self.bounds
        if x < b[0]:
            return 6
        for i in range(1, 6):
            if x < b[i]:
                return 6 - i
        return 0

    def zone(self, x: float, xdot: float) -> str:
        if xdot < 0.0:
            return 'd-e-a'
        return 'a-b' if x < self.z0 else 'b-c-d'

    def orifice_coefficient(self, x: Any) -> np.ndarray:
        """K(x) = bcd_level k11 (1 + A_f^2 / A(x)^2) [N s^2/m^2] with the model's covering."""
        return orifice_coefficient(x, self.table, self.bcd_level)

    def describe(self) -> dict[str, Any]:
        return {'model': self.name, 'C0': self.C0, 'F_const': self.F_const,
                'bcd_level': self.bcd_level, 'k11': self.k11, 'stage_bounds': self.bounds,
                'covering': self.table.covering}


class SimplifiedDamper(_OrificeDamper):
    """Eqs. 41-42, the paper's simplified parametric model (:func:`simplified_force`)."""

    name = 'simplified'

    def __init__(self, p: DamperParams, case: DamperCase) -> None:
        super().__init__(p, case)
        self.law = p.compression_law
        # [m/s] knee of the saturating compression laws
        self.v_sat = self.F_const / self.C0 if self.law == 'tanh_c0' else p.compression_v_t

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        """:func:`simplified_force` for floats (pure Python, :func:`simplified_scalar`)."""
        if xdot >= 0.0 and x < self.x_ab:
            return self.C0 * xdot                           # Eq. 41, first line (a-b)
        return simplified_scalar(x, xdot, self.table, self.C0, self.F_const, self.bcd_level,
                                 self.v_sat)[0]

    def forces(self, x: Any, xdot: Any) -> np.ndarray:
        """:meth:`force` on arrays."""
        return simplified_force(x, xdot, self.table, self.C0, self.F_const, self.bcd_level, self.v_sat)

    def extension_speed(self, x: float, F: float) -> float:
        """Inverse of the extension law: xdot >= 0 [m/s] giving force F >= 0 [N] at stroke x."""
        w, Ku = zone_scalar(x, self.table)
        a = w * self.bcd_level * Ku
        b = (1.0 - w) * self.C0
        return 2.0 * F / (b + math.sqrt(b * b + 4.0 * a * F)) if F > 0.0 else 0.0

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d['compression_law'] = self.law
        d['compression_v_t'] = self.v_sat
        return d


class FullDamper(_OrificeDamper):
    """Eqs. 24-40: orifice flow in extension, shim-stack law in compression (:func:`full_force`)."""

    name = 'full'

    def __init__(self, p: DamperParams, case: DamperCase) -> None:
        super().__init__(p, case)
        # a-b: Eq. 31 with A_6 (``full_ab: eq31``) or the least-squares fit of C0 (``fit``)
        self.K_ab = float(ab_coefficient(self.table, self.C0, self.bcd_level))
        # compression: Eq. 39 with k13 such that k13 v_ref^(2/3) = k13_ratio F_const
        self.k13 = p.k13_ratio * self.F_const / p.v_ref ** (2.0 / 3.0)

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        """:func:`full_force` for floats (pure Python, :func:`full_scalar`)."""
        if xdot >= 0.0 and x < self.x_ab:
            return self.K_ab * xdot * xdot                  # Eq. 31 with A_6
        return full_scalar(x, xdot, self.table, self.K_ab, self.k13, self.bcd_level)[0]

    def forces(self, x: Any, xdot: Any) -> np.ndarray:
        """:meth:`force` on arrays."""
        return full_force(x, xdot, self.table, self.K_ab, self.k13, self.bcd_level)

    def extension_speed(self, x: float, F: float) -> float:
        """Inverse of the extension law: xdot >= 0 [m/s] giving force F >= 0 [N] at stroke x."""
        w, Ku = zone_scalar(x, self.table)
        a = (1.0 - w) * self.K_ab + w * self.bcd_level * Ku
        return math.sqrt(F / a) if F > 0.0 else 0.0

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d.update(K_ab=self.K_ab, k13=self.k13, full_ab=self.table.full_ab)
        return d


DAMPERS: dict[str, type[DamperModel]] = {
    'linear': LinearDamper,
    'simplified': SimplifiedDamper,
    'full': FullDamper,
}
"""Registry of the base damper models by name."""


def make_damper(spec: str | Mapping[str, Any] | type[DamperModel] | DamperModel | None,
                params: PantographParams, case: int | None = None) -> DamperModel:
    """Build a damper model.

    Parameters
    ----------
    spec : str, mapping, class or instance, optional
        A name of :data:`DAMPERS`; a mapping ``{'base': name, 'case': n, 'effects': [...]}``
        (a model file written by ``panto diagnose``, see :mod:`panto_ros.model.damper_effects`);
        a :class:`DamperModel` subclass (called with ``(damper_params, case_params)``);
        an instance (returned as is).  ``None``: the parameter file's ``damper.model``.
    params : PantographParams
    case : int, optional
        Damper case; default ``params.damper.case``.

    Raises
    ------
    ScenarioError
        For an unknown model name (the message lists the valid ones) or case.
    """
    if isinstance(spec, DamperModel):
        return spec
    p = params.damper
    if isinstance(spec, Mapping):
        from panto_ros.model.damper_effects import build_extended
        return build_extended(spec, params)
    case = p.case if case is None else case
    if case not in p.cases:
        raise ScenarioError(f'unknown damper case {case!r}; valid cases: '
                            f'{", ".join(str(c) for c in sorted(p.cases))}')
    if spec is None:
        spec = p.model
    if isinstance(spec, type) and issubclass(spec, DamperModel):
        return spec(p, p.cases[case])
    if spec == 'linear':
        return LinearDamper(p.C_lin)
    if spec not in DAMPERS:
        from panto_ros.model.damper_effects import build_extended, load_model_file
        if isinstance(spec, str) and spec.endswith(('.yaml', '.yml', '.json')):
            return build_extended(load_model_file(spec), params)
        raise ScenarioError(f'unknown damper model {spec!r}; valid models: '
                            f'{", ".join(DAMPERS)} or a model file (.yaml/.json)')
    return DAMPERS[spec](p, p.cases[case])


def check_force(value: float, where: str) -> float:
    """Refuse a non-finite damper force (it would poison the integration)."""
    if not math.isfinite(value):
        raise ParameterError(where, value, 'damper force is not finite')
    return value
