"""An independent damper bench generator: the truth of the diagnosis tests and benchmark.

Written from the physics, sharing NOTHING with ``panto_ros.model`` or ``panto_ros.analysis.synth``
(no import of either; the only shared input is the parameter file ``config/pantograph.yaml``,
read here with plain YAML).  Its laws deliberately differ from the project's where a real damper
may differ:

* extension a-b: ``F = C_e v_r (v / v_r)^n`` (laminar n = 1, or a valve with n 0.85-1.15);
* shielding zone b-c-d: outflow orifices A_f in series with the still-open rod orifices
  ``F = rho A_x^3 v^2 / (2 Cd^2) (1/A_f^2 + 1/A_in(x)^2)`` (Bernoulli through two orifices),
  where each rod orifice is covered *gradually* by the piston edge (circular-segment area);
* compression: relief valve of one of three families -- ``constant`` (-F_c for every v < 0),
  ``tanh`` (-F_c tanh(|v| / v_t)) and ``min`` (-min(F_c, F_c |v| / v_t)), transition velocity
  v_t 1-60 mm/s;
* effects (own forms): seal friction ``F_f v / sqrt(v^2 + v_e^2)``, a series spring integrated
  by backward Euler at twice the sample rate with bisection on the damper rate, fluid inertia
  from the analytic acceleration, a force-sensor delay evaluated exactly from the analytic
  motion, a polytropic gas spring; out of the candidate list: a dead band (backlash) in the rod
  joint and a velocity-squared term.

Excitations: EN 13802-style sine blocks (raised-cosine ramps), random-phase multisines,
band-limited random motion (many random sinusoids, so x, xdot, xddot stay analytic), and slow
strokes into the shielding zone.  Noise: white Gaussian force/stroke/rate noise plus
quantisation.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
PARAM_FILE = os.path.join(HERE, '..', 'config', 'pantograph.yaml')

IN_LIST = ('coulomb_friction', 'series_compliance', 'fluid_inertia', 'sensor_delay', 'gas_spring')
OUT_OF_LIST = ('dead_band', 'velocity_squared')
TYPICAL = {   # typical size in the unit the diagnosis reports (its SIZE parameter)
    'coulomb_friction': 40.0,      # F_fric [N]
    'series_compliance': 1.0e6,    # k_s [N/m]
    'fluid_inertia': 15.0,         # m_f [kg]
    'sensor_delay': 0.006,         # tau_s [s]
    'gas_spring': -100.0,          # F_gas0 [N] (pushes the rod out)
    'dead_band': 0.4e-3,           # gap [m]
    'velocity_squared': 1.2e4,     # c2 [N s^2/m^2]
}
SIZE_KEY = {'coulomb_friction': 'F_fric', 'series_compliance': 'k_s', 'fluid_inertia': 'm_f',
            'sensor_delay': 'tau_s', 'gas_spring': 'F_gas0'}
NOISE = {'force': (3.0, 0.5), 'x': (3e-6, 1e-6), 'xdot': (1e-4, 1e-5)}   # sigma, LSB (SI)


def _v(node: Any) -> float:
    return float(node['value'] if isinstance(node, dict) else node)


def load_damper_constants(path: str = PARAM_FILE) -> dict[str, float]:
    """Case-2 damper constants and the geometry, read straight from the YAML file."""
    with open(path, encoding='utf-8') as fh:
        d = yaml.safe_load(fh)['damper']
    g = {k: _v(d[k]) for k in ('s_a', 's1', 'ds1', 'ds2', 'D', 'd', 'd0', 'd1', 'd2', 'd3', 'd4',
                               'rho', 'Cd1')}
    c2 = d['cases'][2]
    g.update(C0=_v(c2['C0']), F_const=_v(c2['F_const']), bcd_level=_v(c2['bcd_level']))
    return g


# ---------------------------------------------------------------------------------------------
# the damper's own laws

@dataclass
class Law:
    """The true damper characteristic of one generated record."""

    C_e: float                 # [N s/m] extension slope at v_r
    n_e: float                 # [-] extension exponent
    F_c: float                 # [N] compression relief level
    family: str                # constant | tanh | min
    v_t: float                 # [m/s] compression transition velocity
    bcd: float                 # [-] factor on the shielding-zone orifice law
    g: dict = field(repr=False, default_factory=dict)
    v_r: float = 0.05          # [m/s] reference rate of the extension power law

    def __post_init__(self) -> None:
        g = self.g
        self.A_x = math.pi / 4 * (g['D'] ** 2 - g['d'] ** 2)
        self.A_f = math.pi / 4 * (2 * g['d2'] ** 2 + 2 * g['d3'] ** 2 + g['d4'] ** 2)
        self.z0 = g['s_a'] / 2 - g['s1']
        # edge positions where the piston covers the pairs of rod orifices (centres)
        ds1, ds2 = g['ds1'], g['ds2']
        self.centres = [self.z0 + o for o in (0.0, ds1, ds2, ds1 + ds2, 2 * ds2, ds1 + 2 * ds2)]
        self.k_or = g['rho'] * self.A_x ** 3 / (2 * g['Cd1'] ** 2)

    def open_area(self, x: np.ndarray) -> np.ndarray:
        """Open inflow area [m^2]: the constant orifice d0 plus six rod orifices d1, each covered
        gradually (circular segment) as the piston edge passes over its diameter."""
        r = self.g['d1'] / 2
        A = np.full_like(x, math.pi / 4 * self.g['d0'] ** 2)
        for c in self.centres:
            # covered depth h in [0, 2r] as the edge moves from c - r to c + r
            h = np.clip(x - (c - r), 0.0, 2 * r)
            covered = r * r * np.arccos(np.clip((r - h) / r, -1, 1)) - (r - h) * np.sqrt(np.clip(2 * r * h - h * h, 0, None))
            A = A + (math.pi * r * r - covered)
        return A

    def scalar_fn(self, F_f: float, gas: Any, c2: float):
        """Pure-Python F(x, v) with the stateless effects added (for the series-spring loop)."""
        r = self.g['d1'] / 2
        a0 = math.pi / 4 * self.g['d0'] ** 2
        cen = self.centres
        C_e, n_e, v_r, z0, bcd, kor, iAf2 = (self.C_e, self.n_e, self.v_r, self.z0, self.bcd,
                                             self.k_or, 1 / self.A_f ** 2)
        Fc, vt, fam = self.F_c, self.v_t, self.family

        def f(x: float, v: float) -> float:
            if v >= 0:
                F = C_e * v_r * (v / v_r) ** n_e
                if x >= z0:
                    A = a0
                    for c in cen:
                        hh = min(max(x - (c - r), 0.0), 2 * r)
                        cov = r * r * math.acos(min(max((r - hh) / r, -1.0), 1.0)) \
                            - (r - hh) * math.sqrt(max(2 * r * hh - hh * hh, 0.0))
                        A += math.pi * r * r - cov
                    F = bcd * kor * v * v * (iAf2 + 1 / (A * A))
            elif fam == 'constant':
                F = -Fc
            elif fam == 'tanh':
                F = -Fc * math.tanh(-v / vt)
            else:
                F = -min(Fc, -Fc * v / vt)
            F += F_f * v / math.sqrt(v * v + 1e-6) + c2 * v * abs(v)
            if gas is not None:
                F += gas(x)
            return F
        return f

    def force(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float)
        v = np.asarray(v, float)
        ve = np.maximum(v, 0.0)
        f_ab = self.C_e * self.v_r * (ve / self.v_r) ** self.n_e
        A_in = self.open_area(x)
        f_bcd = self.bcd * self.k_or * ve * ve * (1 / self.A_f ** 2 + 1 / A_in ** 2)
        # in the shielding zone the orifice flow sets the force (Eq.-31-like physics)
        f_ext = np.where(x < self.z0, f_ab, f_bcd)
        u = np.maximum(-v, 0.0)
        if self.family == 'constant':
            f_c = np.where(v < 0, -self.F_c, 0.0)
        elif self.family == 'tanh':
            f_c = -self.F_c * np.tanh(u / self.v_t)
        else:
            f_c = -np.minimum(self.F_c, self.F_c * u / self.v_t)
        return np.where(v >= 0, f_ext, f_c)


# ---------------------------------------------------------------------------------------------
# excitation (analytic x, v, a)

class Motion:
    """A sum of windowed sinusoids and strokes, evaluated analytically at any time."""

    def __init__(self) -> None:
        self.parts: list[tuple[str, float, float, tuple]] = []   # kind, t0, t1, data

    def add_sines(self, t0: float, dur: float, amps, freqs, phases, ramp: float) -> None:
        self.parts.append(('sines', t0, t0 + dur, (np.asarray(amps), np.asarray(freqs),
                                                   np.asarray(phases), ramp)))

    def add_stroke(self, t0: float, x_end: float, T_up: float, hold: float, T_dn: float) -> None:
        self.parts.append(('stroke', t0, t0 + T_up + hold + T_dn, (x_end, T_up, hold, T_dn)))

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, float)
        x, v, a = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
        for kind, t0, t1, data in self.parts:
            m = (t >= t0) & (t < t1)
            if not m.any():
                continue
            tau = t[m] - t0
            if kind == 'sines':
                A, f, ph, ramp = data
                w = 2 * math.pi * f[:, None]
                arg = w * tau[None, :] + ph[:, None]
                s, c = np.sin(arg), np.cos(arg)
                y = (A[:, None] * s).sum(0)
                dy = (A[:, None] * w * c).sum(0)
                ddy = (-A[:, None] * w * w * s).sum(0)
                # raised-cosine window over `ramp` seconds at both ends (product rule)
                dur = t1 - t0
                W, dW, ddW = _window(tau, dur, ramp)
                x[m], v[m], a[m] = W * y, dW * y + W * dy, ddW * y + 2 * dW * dy + W * ddy
            else:
                X, Tu, H, Td = data
                xs, vs, as_ = np.zeros_like(tau), np.zeros_like(tau), np.zeros_like(tau)
                up = tau < Tu
                u = tau[up] / Tu
                xs[up] = X * 0.5 * (1 - np.cos(math.pi * u))
                vs[up] = X * 0.5 * math.pi / Tu * np.sin(math.pi * u)
                as_[up] = X * 0.5 * (math.pi / Tu) ** 2 * np.cos(math.pi * u)
                hd = (tau >= Tu) & (tau < Tu + H)
                xs[hd] = X
                dn = tau >= Tu + H
                u = (tau[dn] - Tu - H) / Td
                xs[dn] = X * 0.5 * (1 + np.cos(math.pi * u))
                vs[dn] = -X * 0.5 * math.pi / Td * np.sin(math.pi * u)
                as_[dn] = -X * 0.5 * (math.pi / Td) ** 2 * np.cos(math.pi * u)
                x[m], v[m], a[m] = xs, vs, as_
        return x, v, a


def _window(tau: np.ndarray, dur: float, ramp: float):
    W, dW, ddW = np.ones_like(tau), np.zeros_like(tau), np.zeros_like(tau)
    k = math.pi / ramp
    for sel, u, sgn in ((tau < ramp, tau, 1.0), (tau > dur - ramp, dur - tau, -1.0)):
        uu = u[sel]
        W[sel] = 0.5 * (1 - np.cos(k * uu))
        dW[sel] = sgn * 0.5 * k * np.sin(k * uu)
        ddW[sel] = 0.5 * k * k * np.cos(k * uu)
    return W, dW, ddW


# EN 13802-style blocks written for this generator: (amplitude [m], frequency [Hz])
SINE_TABLE = ((0.012, 0.4), (0.008, 1.0), (0.005, 2.0), (0.003, 4.0), (0.002, 6.0),
              (0.0012, 10.0), (0.0008, 15.0))


def make_motion(kind: str, duration: float, rng: np.random.Generator, z0: float) -> Motion:
    """An excitation programme: 'sines', 'multisine' or 'random', each with shielding strokes."""
    m = Motion()
    t = 0.3
    n_strokes = max(2, int(duration // 8))
    stroke_every = duration / n_strokes
    next_stroke = 0.5 * stroke_every
    while t < duration - 1.0:
        if t >= next_stroke:
            X = z0 + rng.uniform(0.008, 0.022)
            Tu, H, Td = rng.uniform(1.0, 1.6), 0.2, rng.uniform(0.8, 1.3)
            m.add_stroke(t, X, Tu, H, Td)
            t += Tu + H + Td + 0.2
            next_stroke += stroke_every
            continue
        if kind == 'sines':
            A, f = SINE_TABLE[rng.integers(len(SINE_TABLE))]
            A *= rng.uniform(0.7, 1.3)
            ncyc = max(3, int(round(rng.uniform(1.5, 3.0) * f)))
            dur = ncyc / f
            m.add_sines(t, dur, [A], [f], [0.0], min(1.0 / f, dur / 4))
        else:
            dur = rng.uniform(3.0, 5.0)
            if kind == 'multisine':
                f = np.geomspace(0.3, 12.0, 14) * rng.uniform(0.95, 1.05, 14)
            else:   # band-limited random: many lines with Rayleigh amplitudes, 0.2-8 Hz
                f = rng.uniform(0.2, 8.0, 60)
            ph = rng.uniform(0, 2 * math.pi, f.size)
            amp = (1.0 / f) * (rng.rayleigh(1.0, f.size) if kind == 'random' else 1.0)
            # scale to a peak rate of 0.06-0.15 m/s and a peak stroke below 15 mm
            tt = np.linspace(0, dur, 4000)
            y = (amp[:, None] * np.sin(2 * math.pi * f[:, None] * tt + ph[:, None])).sum(0)
            dy = (amp[:, None] * 2 * math.pi * f[:, None]
                  * np.cos(2 * math.pi * f[:, None] * tt + ph[:, None])).sum(0)
            s = min(rng.uniform(0.06, 0.15) / np.abs(dy).max(), 0.015 / np.abs(y).max())
            m.add_sines(t, dur, amp * s, f, ph, 0.4)
        t += dur + 0.1
    return m


# ---------------------------------------------------------------------------------------------
# effects (own forms)

def _series_spring(law: Law, F_f: float, Fg: Any, c2: float, x: np.ndarray, v: np.ndarray,
                   dt: float, k_s: float, sub: int = 8) -> np.ndarray:
    """Damper in series with a spring k_s: backward Euler on the spring deflection d at
    ``sub`` steps per sample (error ~ h / (2 C / k_s), 0.3 % of the lag at 8 kHz); the damper
    rate v_d solves F(x - d, v_d) = k_s d, an increasing function of v_d even with the flat
    relief law, by the Illinois (regula falsi) method inside an expanding bracket."""
    f1 = law.scalar_fn(F_f, Fg, c2)
    n = x.size
    out = np.empty(n)
    h = dt / sub
    xl, vl = x.tolist(), v.tolist()
    d = f1(xl[0], vl[0]) / k_s
    vd = vl[0]
    for i in range(n):
        for s in range(sub):
            w = (s + 1) / sub
            xs = (xl[i - 1] * (1 - w) + xl[i] * w) if i else xl[0]
            vs = (vl[i - 1] * (1 - w) + vl[i] * w) if i else vl[0]

            def g(u: float) -> float:
                dn = d + h * (vs - u)
                return f1(xs - dn, u) - k_s * dn
            lo, hi = vd - 0.005, vd + 0.005
            glo, ghi = g(lo), g(hi)
            while glo > 0:
                lo -= 0.05
                glo = g(lo)
            while ghi < 0:
                hi += 0.05
                ghi = g(hi)
            side = 0
            for _ in range(60):
                u = (lo * ghi - hi * glo) / (ghi - glo) if ghi != glo else 0.5 * (lo + hi)
                gu = g(u)
                if abs(gu) < 1e-7 or hi - lo < 1e-12:
                    break
                if gu > 0:
                    hi, ghi = u, gu
                    if side == 1:
                        glo *= 0.5
                    side = 1
                else:
                    lo, glo = u, gu
                    if side == -1:
                        ghi *= 0.5
                    side = -1
            vd = u
            d = d + h * (vs - vd)
        out[i] = k_s * d
    return out


def _play(x: np.ndarray, gap: float) -> np.ndarray:
    """Backlash (play operator) of total width ``gap`` [m]: the rod follows the joint only when
    the gap is closed."""
    y = np.empty_like(x)
    h = gap / 2
    yy = float(x[0])
    for i, xi in enumerate(x.tolist()):
        if xi - yy > h:
            yy = xi - h
        elif yy - xi > h:
            yy = xi + h
        y[i] = yy
    return y


@dataclass
class Record:
    t: np.ndarray
    x: np.ndarray
    force: np.ndarray
    xdot: np.ndarray | None
    truth: dict[str, Any]


def generate(effects: dict[str, float] | None = None, *, seed: int, duration: float = 20.0,
             rate: float = 1000.0, excitation: str = 'sines', family: str = 'tanh',
             v_t: float | None = None, C_scale: float = 1.0, F_scale: float = 1.0,
             n_e: float = 1.0, noise: float = 1.0, with_xdot: bool = True) -> Record:
    """One bench record.

    effects : {name: size} with sizes in the unit of :data:`TYPICAL` (F_fric [N], k_s [N/m],
        m_f [kg], tau_s [s], F_gas0 [N], dead_band gap [m], velocity_squared c2 [N s^2/m^2]).
    family, v_t : compression relief law and its transition velocity [m/s] (None: the
        Case-2 value F_const / C0 for tanh/min).
    C_scale, F_scale : factors on Case 2's C0 and F_const; n_e the extension exponent.
    """
    effects = dict(effects or {})
    rng = np.random.default_rng(seed)
    g = load_damper_constants()
    C = g['C0'] * C_scale
    Fc = g['F_const'] * F_scale
    if v_t is None:
        v_t = Fc / C
    law = Law(C_e=C, n_e=n_e, F_c=Fc, family=family, v_t=v_t,
              bcd=g['bcd_level'] * rng.uniform(0.9, 1.1), g=g)
    dt = 1.0 / rate
    t = np.arange(int(round(duration * rate))) * dt
    motion = make_motion(excitation, duration, rng, law.z0)
    tau = effects.get('sensor_delay', 0.0)
    x, v, a = motion(t - tau)          # the force sensor reports the force of t - tau
    x_now, v_now, _ = motion(t)

    F_f = effects.get('coulomb_friction', 0.0)
    Fg0 = effects.get('gas_spring', 0.0)
    c2 = effects.get('velocity_squared', 0.0)
    # polytropic gas: F = -p0 A_r (V0 / (V0 - A_r x))^kappa, A_r rod area; V0 so that k ~ 3 kN/m
    A_r = math.pi / 4 * g['d'] ** 2
    kappa = 1.3
    V0 = 3.0e-5    # [m^3] gas volume at mid-stroke: calibrated to k_gas ~ 0.5 kN/m per 100 N preload (inside 0.2-5 kN/m)

    def extra(xx: np.ndarray, vv: np.ndarray) -> np.ndarray:
        e = F_f * vv / np.sqrt(vv * vv + 1e-6)
        if Fg0:
            e = e + Fg0 * (V0 / (V0 + A_r * xx)) ** kappa
        if c2:
            e = e + c2 * vv * np.abs(vv)
        return e

    xd, vd = x, v
    if 'dead_band' in effects:
        xd = _play(x, effects['dead_band'])
        vd = np.gradient(xd, dt)
    if 'series_compliance' in effects:
        gas = (lambda xx: Fg0 * (V0 / (V0 + A_r * xx)) ** kappa) if Fg0 else None
        F = _series_spring(law, F_f, gas, c2, xd, vd, dt, effects['series_compliance'])
    else:
        F = law.force(xd, vd) + extra(xd, vd)
    F = F + effects.get('fluid_inertia', 0.0) * a

    def noisy(y: np.ndarray, key: str) -> np.ndarray:
        s, lsb = NOISE[key]
        y = y + rng.normal(0.0, s * noise, y.size)
        return np.round(y / lsb) * lsb

    truth = {'effects': effects, 'family': family, 'v_t': v_t, 'C0': C, 'F_const': Fc, 'n_e': n_e,
             'bcd': law.bcd, 'excitation': excitation, 'noise': noise, 'seed': seed,
             'gas_k': (-Fg0 * kappa * A_r / V0) if Fg0 else 0.0}
    return Record(t, noisy(x_now, 'x'), noisy(F, 'force'),
                  noisy(v_now, 'xdot') if with_xdot else None, truth)


def draw_case(rng: np.random.Generator, kind: str, duration: float = 20.0) -> tuple[dict, dict]:
    """Random generator arguments for one benchmark/test case.

    kind: 'none' (law and parameter mismatch only), an in-list effect name, 'two' (two in-list
    effects), or an out-of-list name.  Returns (effects, kwargs of :func:`generate`).
    """
    fam = str(rng.choice(['constant', 'tanh', 'min']))
    kw = dict(seed=int(rng.integers(1 << 30)), duration=duration,
              excitation=str(rng.choice(['sines', 'multisine', 'random'])), family=fam,
              v_t=float(np.exp(rng.uniform(math.log(0.001), math.log(0.06)))),
              C_scale=float(rng.uniform(0.75, 1.25)), F_scale=float(rng.uniform(0.75, 1.25)),
              n_e=float(rng.choice([1.0, 1.0, rng.uniform(0.85, 1.15)])),
              noise=float(rng.uniform(1.0, 3.0)), with_xdot=bool(rng.integers(2)))
    def size(e: str) -> float:
        return TYPICAL[e] * float(rng.uniform(0.5, 2.0))
    if kind == 'none':
        eff: dict[str, float] = {}
    elif kind == 'two':
        a, b = rng.choice(list(IN_LIST), 2, replace=False)
        eff = {str(a): size(str(a)), str(b): size(str(b))}
    else:
        eff = {kind: size(kind)}
    return eff, kw
