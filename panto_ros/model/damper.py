"""Hydraulic damper models F_d(x, xdot) (Eqs. 24-43).

Conventions (Eq. 43): ``x = s - s0`` is the stroke from mid-stroke [m], extension positive;
``xdot`` [m/s]; the force F_d [N] is a *tension*: extension gives F_d > 0, compression F_d < 0.
Lowering the pantograph extends the damper, raising compresses it (ds/dalpha < 0).

Models, selected by name (``DAMPERS``) or given as a class:

``linear``
    The single-parameter baseline of earlier studies, F = C_lin xdot.
``simplified``
    Eqs. 41-42: C0 xdot in early extension (a-b); in the shielding zone (b-c-d) the orifice law
    ``bcd_level * k11 (1 + A_f^2 / A_n^2) xdot^2`` with A_n stepping down from A_5 to A_0 as the
    rod orifices are covered (Eq. 42); in compression the relief-valve level F_const.
``full``
    Eqs. 24-40: the orifice law in the whole extension stroke (A_6 = every orifice open in a-b)
    and the shim-stack law F = -k13 |xdot|^(2/3) (Eq. 39) in compression.

The compression law of ``simplified`` is a documented choice (``damper.compression_law``):
``tanh`` (default) ``F = -F_const tanh(C0 |xdot| / F_const)``, ``min`` ``-min(F_const, C0|xdot|)``,
or ``constant`` ``-F_const`` for every xdot < 0 as printed.  Taken as printed, Case 1's F_const
reflected to the head exceeds the 70 N uplift and the pantograph cannot hold contact
(parameters.md §6); a law that is viscous at low speed and saturates at F_const -- as Eq. 39 also
vanishes at xdot = 0 -- restores the paper's behaviour.

How ``simplified`` and ``full`` agree (what the paper claims, checked in ``test_damper``):

* b-c-d: both use Eq. 31 with the same k11 and A_n: identical (to rounding).
* a-b: the full model's quadratic law is scaled so that its least-squares linearisation over
  0 <= xdot <= v_ref equals C0 ("the difference ... is not obvious"); the RMS difference
  over that range is then 11.2 % of the peak force (exactly sqrt(0.0125)).
* compression: Eq. 39 with k13 chosen so that it equals F_const at |xdot| = v_ref
  (``k13_ratio`` = 1); it changes by the factor 2^(2/3) = 1.59 when the speed doubles ("speed
  weakly affects the damping force").
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from panto_ros.errors import ParameterError, ScenarioError
from panto_ros.model.params import DamperCase, DamperParams, PantographParams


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
    end of the stroke only A_0 (the constant orifice) is open.
    """
    z0 = p.s_a / 2.0 - p.s1
    return [z0, z0 + p.ds1, z0 + p.ds2, z0 + p.ds1 + p.ds2, z0 + 2.0 * p.ds2,
            z0 + p.ds1 + 2.0 * p.ds2]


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
        A_x, A_f, A_n = orifice_areas(p)
        self.k11 = k11_of(p)
        self.bounds = stage_bounds(p)
        # K_n = bcd_level * k11 (1 + A_f^2/A_n^2) for n = 0..6
        self.K = [self.bcd_level * self.k11 * (1.0 + A_f ** 2 / a ** 2) for a in A_n]
        self.z0 = self.bounds[0]

    def open_orifices(self, x: float) -> int:
        """n of Eq. 27: rod orifices still open at stroke x (6 before the shielding zone)."""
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

    def _shielded(self, x: float, xdot: float) -> float:
        return self.K[self.open_orifices(x)] * xdot * xdot

    def describe(self) -> dict[str, Any]:
        return {'model': self.name, 'C0': self.C0, 'F_const': self.F_const,
                'bcd_level': self.bcd_level, 'k11': self.k11, 'stage_bounds': self.bounds}


class SimplifiedDamper(_OrificeDamper):
    """Eqs. 41-42, the paper's simplified parametric model."""

    name = 'simplified'

    def __init__(self, p: DamperParams, case: DamperCase) -> None:
        super().__init__(p, case)
        self.law = p.compression_law
        self.v_sat = self.F_const / self.C0   # [m/s] knee of the saturating laws

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        if xdot >= 0.0:
            if x < self.z0:
                return self.C0 * xdot                       # Eq. 41, first line (a-b)
            return self._shielded(x, xdot)                  # Eq. 42 (b-c-d)
        # compression (d-e-a): relief-valve level F_const
        if self.law == 'tanh':
            return -self.F_const * math.tanh(-xdot / self.v_sat)
        if self.law == 'min':
            return -min(self.F_const, -self.C0 * xdot)
        return -self.F_const                                # as printed

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d['compression_law'] = self.law
        return d


class FullDamper(_OrificeDamper):
    """Eqs. 24-40: orifice flow in extension, shim-stack law in compression."""

    name = 'full'

    def __init__(self, p: DamperParams, case: DamperCase) -> None:
        super().__init__(p, case)
        # a-b: quadratic law with every orifice open; its scale is set so that the least-squares
        # line through the origin over [0, v_ref] has slope C0 (int x^3 / int x^2 = 3/4 v_ref).
        self.K_ab = 4.0 * self.C0 / (3.0 * p.v_ref)
        # compression: Eq. 39 with k13 such that k13 v_ref^(2/3) = k13_ratio F_const
        self.k13 = p.k13_ratio * self.F_const / p.v_ref ** (2.0 / 3.0)

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        if xdot >= 0.0:
            if x < self.z0:
                return self.K_ab * xdot * xdot              # Eq. 31 with A_6
            return self._shielded(x, xdot)                  # Eq. 31 with A_5..A_0
        return -self.k13 * (-xdot) ** (2.0 / 3.0)           # Eq. 39

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d.update(K_ab=self.K_ab, k13=self.k13)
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


# -- array form of the base laws, for the batch stepper (panto_ros.sim.batch) ------------------
# The laws above stay the one definition: ``batch_force`` reads each model's own attributes,
# evaluates the same expressions on arrays (one element per case) and, before it is used,
# checks itself against every model's scalar ``force`` at points on both sides of each stage
# bound and in both directions.  If a law changes (or a subclass overrides ``force``) and the
# array form no longer matches, it returns None and the batch calls the scalar laws per case.

def _first_open_stage(x: Any, bounds: Any) -> Any:
    """n of Eq. 27 for arrays: 6 - (first i with x < b_i), 0 past the last bound."""
    import numpy as np
    below = x[:, None] < bounds
    first = np.where(below.any(axis=1), below.argmax(axis=1), 6)
    return 6 - first


def _array_law(models: list) -> Any:
    import numpy as np
    cls = type(models[0])
    if cls is LinearDamper:
        C = np.array([m.C_lin for m in models])
        return lambda x, xdot: C * xdot
    if cls not in (SimplifiedDamper, FullDamper):
        return None
    z0 = np.array([m.z0 for m in models])
    bounds = np.array([m.bounds for m in models])
    K = np.array([m.K for m in models])
    rows = np.arange(len(models))
    if cls is SimplifiedDamper:
        laws = {m.law for m in models}
        if len(laws) != 1:
            return None
        law = laws.pop()
        C0 = np.array([m.C0 for m in models])
        F_const = np.array([m.F_const for m in models])
        v_sat = np.array([m.v_sat for m in models])

        def ab(x: Any, xdot: Any) -> Any:
            return C0 * xdot                                  # Eq. 41 (a-b)

        def comp(xdot: Any) -> Any:                           # d-e-a
            if law == 'tanh':
                return -F_const * np.tanh(-xdot / v_sat)
            if law == 'min':
                return -np.minimum(F_const, -C0 * xdot)
            return -F_const + 0.0 * xdot
    else:
        K_ab = np.array([m.K_ab for m in models])
        k13 = np.array([m.k13 for m in models])

        def ab(x: Any, xdot: Any) -> Any:
            return K_ab * xdot * xdot                         # Eq. 31 with A_6

        def comp(xdot: Any) -> Any:                           # Eq. 39
            # CPython's pow per element: numpy's power differs from it in the last bit, and
            # this law's infinite slope at x_dot = 0 amplifies that at rest a millionfold
            p = np.array([(-v) ** (2.0 / 3.0) if v < 0.0 else 0.0 for v in xdot.tolist()])
            return -k13 * p

    def force(x: Any, xdot: Any) -> Any:
        F = ab(x, xdot)
        zone = x >= z0
        if zone.any():                                        # Eq. 42 (b-c-d)
            Kn = K[rows, _first_open_stage(x, bounds)]
            F = np.where(zone, Kn * xdot * xdot, F)
        ext = xdot >= 0.0
        if not ext.all():
            F = np.where(ext, F, comp(xdot))
        return F
    return force


def batch_force(models: Any) -> Any:
    """F_d(x, x_dot) [N] of many stateless base models at once, or None.

    Parameters
    ----------
    models : sequence of DamperModel
        One per case, all of the same class (linear, simplified or full).

    Returns
    -------
    callable or None
        ``force(x, x_dot)`` on arrays of shape (len(models),), equal to each model's scalar
        :meth:`DamperModel.force` (checked here at probe points around every stage bound, in
        both directions, to 1e-12 relative); None if there is no array form for these models
        or it does not match their scalar laws.
    """
    import numpy as np
    models = list(models)
    if not models or any(type(m) is not type(models[0]) or m.stateful for m in models):
        return None
    if _array_law(models) is None:
        return None
    probe = models[:2] + models[-1:]                # the same expressions for every model
    law = _array_law(probe)
    pts_x = [-0.07, -0.034, 0.0, 0.07]
    for m in probe:
        for b in getattr(m, 'bounds', ()):
            pts_x += [b - 1e-4, b + 1e-4]
    for xv in pts_x:
        for vv in (-1.0, -0.05, -1e-3, 0.0, 1e-3, 0.05, 1.0):
            x = np.full(len(probe), xv)
            v = np.full(len(probe), vv)
            want = np.array([m.force(xv, vv, None) for m in probe])
            if not np.allclose(law(x, v), want, rtol=1e-12, atol=1e-9):
                return None
    return _array_law(models)
