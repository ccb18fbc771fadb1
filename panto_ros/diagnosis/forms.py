"""Step 3: the damper baseline's structure -- law families with free form parameters.

The project's simplified damper (Eqs. 41-42, :mod:`panto_ros.model.damper`) has one
compression law (``damper.compression_law``, default ``tanh`` with its transition velocity tied
to ``F_const / C0``) and a linear a-b extension law.  A real relief valve may open at a few
mm/s, or saturate sharply, and an extension valve may not be linear; no parameter of the
nominal law absorbs that, and a candidate effect would soak up the misfit.  The forms here
are fitted as baseline candidates before (and in competition with) the effects:

``nominal``   the parameter file's law (``damper.compression_law`` with its ``compression_v_t``,
              or F_const / C0 for ``tanh_c0``; the covering of ``damper.covering``): what the
              model file can hold
``constant``  F = -F_const for every xdot < 0 (Eq. 41 as printed)
``tanh``      F = -F_const tanh(|xdot| / v_t), v_t free
``min``       F = -min(F_const, F_const |xdot| / v_t), v_t free
``exponent``  a-b extension ``C0 v_r (xdot / v_r)^n_e`` with n_e free (linearity check),
              v_r = ``damper.v_ref`` (0.05 m/s, the parameter file)
``covering``  b-c-d: each rod orifice is covered *gradually* over a width w_cov [m] centred
              on its stage bound (Eq. 42 steps at once, a real piston edge sweeps over the
              hole's diameter), A_n(x) = A_0 + sum_i clip((b_i + w/2 - x) / w, 0, 1) A_1

The b-c-d law is Eq. 42 (``bcd_level`` times the orifice law of
:class:`panto_ros.model.damper_effects.BaseLaw`) in every form.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

COMPRESSION_FAMILIES = ('constant', 'tanh', 'min')
V_T_BOUNDS = (2e-4, 0.3)
"""Bounds of the transition velocity v_t [m/s] (0.2 mm/s to 0.3 m/s)."""
V_T_GRID = (0.001, 0.002, 0.004, 0.008, 0.015, 0.03, 0.05, 0.08, 0.15)
"""Global starts of v_t [m/s] (the objective has a minimum per knee position)."""
N_E_BOUNDS = (0.4, 2.0)
W_COV_BOUNDS = (1e-5, 5e-3)
"""Bounds of the covering width w_cov [m] (0.01-5 mm)."""
W_COV_GRID = (2e-4, 5e-4, 1e-3, 2e-3, 4e-3)


class Law:
    """Vectorised base law with form parameters, over the project's damper geometry."""

    def __init__(self, base: str, params: Any, case: int) -> None:
        from panto_ros.model.damper import make_damper
        from panto_ros.model.damper_effects import BaseLaw
        self.base = base
        self.nominal_model = make_damper(base, params, case=case)
        self.bl, self.theta_nom = BaseLaw.of_model(self.nominal_model)
        self.kind = self.bl.kind
        self.names = self.bl.names
        self.nominal_family = params.damper.compression_law if self.kind == 'simplified' else 'nominal'
        self.v_r = float(params.damper.v_ref)
        self.z0 = float(self.bl.z0) if self.kind != 'linear' else float('inf')
        self.has_forms = self.kind == 'simplified'
        t = self.bl.table if self.kind != 'linear' else None
        # strokes below this [m] are ahead of the first rod orifice's edge: there the zone
        # weight is exactly 0 and the project's law takes its a-b-only path
        # (panto_ros.model.damper._before_zone)
        self.edge = (float(t.bounds[0]) - (0.5 * t.d1 if t.covering == 'circular' else 0.0)
                     if t is not None else math.inf)
        # the zone entry [m]: across the first rod orifice (b0 -+ d1/2), where the a-b law
        # hands over to the orifice law -- gradually as the orifice is covered (the project),
        # or at one edge position anywhere across it (a sharper valve, another geometry)
        self.entry = ((float(t.bounds[0]) - 0.5 * t.d1, float(t.bounds[0]) + 0.5 * t.d1)
                      if t is not None else None)
        if self.has_forms:
            from panto_ros.model.damper import k11_of, orifice_areas
            _, A_f, A_n = orifice_areas(params.damper)
            self.k11, self.A_f2 = k11_of(params.damper), A_f ** 2
            self.A0, self.A1 = A_n[0], A_n[1] - A_n[0]

    def K_bcd(self, x: np.ndarray, w: float) -> np.ndarray:
        """Orifice-law factor k11 (1 + A_f^2 / A_n(x)^2) [N s^2/m^2] (bcd_level 1): w <= 0 the
        project's own covering (``damper.covering``: circular segments or Eq. 42's steps,
        :func:`panto_ros.model.damper.orifice_coefficient`); w > 0 the linear covering over a
        free width w of the ``covering`` form."""
        if w <= 0.0:
            from panto_ros.model.damper import orifice_coefficient
            return orifice_coefficient(x, self.bl.table)
        A = np.full_like(x, self.A0)
        for b in self.bl.bounds:
            A = A + np.clip((b + 0.5 * w - x) / w, 0.0, 1.0) * self.A1
        return self.k11 * (1.0 + self.A_f2 / (A * A))

    def hand_over(self, x: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray]:
        """(A(x), B(x)) of the extension law ``F = A f_ab + bcd_level B xdot^2``: ``A = 1 - s``,
        ``B = s K_bcd(x, w)``, with s the covered share of the first rod orifice -- the a-b law
        hands over to the orifice law as that orifice is covered, in every form (the project's
        covering for w <= 0, :func:`panto_ros.model.damper.zone_weight`; the linear one of width
        w otherwise).  One hand-over for all forms: at n_e = 1 and w -> 0 a form *is* the
        project's law, so a fit crosses 1 without a jump.  Samples ahead of the first orifice's
        edge take A = 1, B = 0 without the orifice geometry (most of a record)."""
        x = np.asarray(x, dtype=float)
        b0 = float(self.bl.bounds[0])
        edge = self.edge if w <= 0.0 else b0 - 0.5 * w
        A, B = np.ones(x.shape), np.zeros(x.shape)
        inz = x >= edge
        if np.any(inz):
            xz = x[inz]
            if w <= 0.0:
                from panto_ros.model.damper import _zone
                sh, K = _zone(xz, self.bl.table)
            else:
                sh, K = np.clip((xz - b0 + 0.5 * w) / w, 0.0, 1.0), self.K_bcd(xz, w)
            A[inz], B[inz] = 1.0 - sh, sh * K
        return A, B

    def project_force(self, theta: tuple[float, ...], x: np.ndarray, v: np.ndarray,
                      visc: float | np.ndarray = 1.0) -> np.ndarray:
        """:meth:`BaseLaw.force` of the project, evaluated apart on the samples ahead of the
        first rod orifice (where the law needs no orifice geometry) and on the rest: the same
        numbers, but the covered-orifice geometry (six circular segments per sample, most of
        a fit's time) is computed only where the stroke reaches b-c-d."""
        if self.kind == 'linear':
            return self.bl.force(theta, x, v, visc)
        x = np.asarray(x, dtype=float)
        inz = x >= self.edge
        n_in = int(np.count_nonzero(inz))
        if n_in == 0 or n_in == x.size:
            return self.bl.force(theta, x, v, visc)
        out = np.empty(x.shape)
        arr = np.ndim(visc) > 0
        for m in (inz, ~inz):
            out[m] = self.bl.force(theta, x[m], v[m], visc[m] if arr else visc)
        return out

    def force(self, family: str, vals: dict[str, float], x: np.ndarray, v: np.ndarray,
              visc: float | np.ndarray = 1.0) -> np.ndarray:
        """F [N] of the base law of ``family`` (see the module docstring).

        Where a form leaves a part of the law at its nominal shape (compression of the
        ``nominal`` family; extension with n_e = 1 and no free covering width) that part is the
        project's own law (:meth:`BaseLaw.force`, i.e. :func:`panto_ros.model.damper.simplified_force`),
        so the nominal form is exactly what the model file and the simulator run.
        """
        if not self.has_forms:
            theta = tuple(vals[n] for n in self.names)
            return self.project_force(theta, x, v, visc)
        C0, F_c, bcd = vals['C0'], vals['F_const'], vals['bcd_level']
        n_e = vals.get('n_e', 1.0)
        w_cov = vals.get('w_cov', 0.0)
        f_proj = self.project_force((C0, F_c, bcd), x, v, visc)
        C = C0 * visc
        if n_e == 1.0 and w_cov <= 0.0:
            f_ext = f_proj
        else:
            ve = np.maximum(v, 0.0)
            f_ab = C * ve if n_e == 1.0 else C * self.v_r * (ve / self.v_r) ** n_e
            A, B = self.hand_over(x, w_cov)
            f_ext = A * f_ab + bcd * B * ve * ve
        if family == 'nominal':
            f_c = f_proj
        else:
            u = np.maximum(-v, 0.0)
            v_t = vals['v_t'] / visc if family != 'constant' else 1.0
            if family == 'tanh':
                f_c = -F_c * np.tanh(u / v_t)
            elif family == 'min':
                f_c = -np.minimum(F_c, F_c * u / v_t)
            else:
                f_c = np.where(v < 0.0, -F_c, 0.0)
        return np.where(v >= 0.0, f_ext, f_c)

    def nominal_v_t(self, vals: dict[str, float]) -> float:
        """Transition velocity [m/s] of the project's compression law at these values."""
        if self.nominal_family == 'tanh_c0':
            return vals['F_const'] / vals['C0']
        return float(self.bl.table.v_t)

    def describe(self, family: str, vals: dict[str, float]) -> dict[str, Any]:
        """The form in words and numbers (JSON-friendly)."""
        fam = self.nominal_family if family == 'nominal' else family
        d: dict[str, Any] = {'compression_family': fam,
                             'tied_to_F_const_over_C0': family == 'nominal' and fam == 'tanh_c0'}
        if self.has_forms:
            if fam != 'constant':
                d['v_t_m_s'] = self.nominal_v_t(vals) if family == 'nominal' else vals['v_t']
            d['extension_exponent'] = vals.get('n_e', 1.0)
            d['covering_width_m'] = vals.get('w_cov', 0.0)
        return d
