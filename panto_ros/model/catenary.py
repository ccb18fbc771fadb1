"""Catenary stiffness seen by a pantograph moving at speed v (Eq. 23)."""
from __future__ import annotations

import math

from panto_ros.errors import ParameterError
from panto_ros.model.params import CatenaryParams


def kmh_to_ms(v_kmh: float) -> float:
    """Speed in km/h to m/s."""
    return v_kmh / 3.6


class Catenary:
    """k_c(v, t) of Eq. 23, as a function of time at a constant speed, or of position.

    Parameters
    ----------
    params : CatenaryParams
    v : float
        Train speed [m/s] (0: stationary, k_c constant at its support value).
    x0 : float
        Position along the line at t = 0 [m]; 0 is a support (Eq. 23 has its maximum there).
    """

    def __init__(self, params: CatenaryParams, v: float = 0.0, x0: float = 0.0) -> None:
        if not math.isfinite(v) or v < 0.0:
            raise ParameterError('speed', v, 'must be finite and >= 0 m/s')
        self.p, self.v, self.x0 = params, v, x0
        self._wc = 2.0 * math.pi / params.L_c
        self._wd = 2.0 * math.pi / params.L_d
        p = params
        # Eq. 23 with cos^2(u/2) = (1 + cos u)/2 collected: K0 + Kc c + Kd d + Kcc c^2
        self._K = (p.k0 * (1.0 + 0.5 * p.a4 + 0.5 * p.a5), p.k0 * (p.a1 + 0.5 * p.a4),
                   p.k0 * (p.a2 + 0.5 * p.a5), p.k0 * p.a3)

    def k_at(self, x: float) -> float:
        """k_c [N/m] at position x [m] along the line (Eq. 23 with x = v t).

        Evaluated with cos^2(u/2) = (1 + cos u)/2, so two cosines instead of four (the
        identity that also makes Eq. 23 over-parameterised); ``test_catenary`` checks it
        against Eq. 23 as printed.
        """
        K0, Kc, Kd, Kcc = self._K
        cc = math.cos(self._wc * x)
        return K0 + (Kc + Kcc * cc) * cc + Kd * math.cos(self._wd * x)

    def k_eq23(self, x: float) -> float:
        """Eq. 23 term by term as printed (the reference for :meth:`k_at`)."""
        p = self.p
        wc, wd = self._wc, self._wd
        return p.k0 * (1.0 + p.a1 * math.cos(wc * x) + p.a2 * math.cos(wd * x)
                       + p.a3 * math.cos(wc * x) ** 2 + p.a4 * math.cos(0.5 * wc * x) ** 2
                       + p.a5 * math.cos(0.5 * wd * x) ** 2)

    def k_c(self, t: float) -> float:
        """k_c [N/m] at time t [s]."""
        return self.k_at(self.x0 + self.v * t)

    def k_c_function(self):
        """k_c(t) as a closure over the constants: the same numbers as :meth:`k_c`, fewer
        attribute look-ups (the monolithic integrator evaluates it three times a step)."""
        K0, Kc, Kd, Kcc = self._K
        wc, wd, x0, v = self._wc, self._wd, self.x0, self.v
        cos = math.cos

        def k_c(t: float) -> float:
            x = x0 + v * t
            cc = cos(wc * x)
            return K0 + (Kc + Kcc * cc) * cc + Kd * cos(wd * x)
        return k_c

    def span_frequencies(self) -> dict[str, float]:
        """Span and dropper passing frequencies v/L_c and v/L_d [Hz]."""
        return {'span': self.v / self.p.L_c, 'dropper': self.v / self.p.L_d}
