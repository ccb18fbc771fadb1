"""Output-error predictor of ``series_compliance``: the damper rod simulated behind its spring.

Physics (the model file's ``series_compliance``, :mod:`panto_ros.model.damper_effects`): a
spring k_s = 1 / c_s (bushes, trapped air, oil compressibility) in series with the damper law
F_b.  With x the measured stroke and x_d the damper's own stroke,

    x - x_d = c_s F,        F = F_b(x_d, xdot_d)                                   (1)

i.e. ``xdot_d = xdot - c_s Fdot``: an ODE in x_d, stiff where the law is steep (time constant
c_s dF_b/dxdot_d, a few ms) and *set-valued* where the law has a force step at zero rate (the
printed Eq. 41's constant relief law: F_b(0) is any value in [-F_const, 0]).  The
equation-error predictor of :mod:`.candidates` evaluates F_b at ``x - c_s F_s``,
``xdot - c_s Fdot_s`` with the *measured* smoothed force; on a step law its damper rate is
rate noise around zero while the damper stalls and the spring unloads, and the law then jumps
between 0 and -F_const.  Here the force is *simulated* instead (output error): (1) integrated
by BDF2 (second order and L-stable, so a saturated or stalled valve cannot make it ring;
backward Euler on the first step), the position dependence of the law (rod-orifice covering,
gas spring) taken at the step's start.  Per step of length h the damper rate u at the step's
end solves, with x_d(n+1) = (4 x_d(n) - x_d(n-1)) / 3 + (2 h / 3) u = b + h' u,

    g(u) = F_b(x_d(n), u) - (x_{n+1} - b - h' u) / c_s = 0,

strictly increasing in u (slope >= h' / c_s) for every monotone law.  The law's force step at
u = 0 is treated as the *maximal monotone graph* of the relief valve (no regularisation): if
the spring force at u = 0 lies in [F_b(0-), F_b(0+)] the damper stalls (u = 0, F the spring
force, the valve closed below its cracking force); otherwise the root lies on one side, where
the law is continuous, and is found by safeguarded Newton inside a bracket (a Newton step
that leaves the bracket, or does not halve |g|, is replaced by the Illinois regula falsi
step).  The simulated force is the predictor: it is what a spring-damper chain driven by the
measured stroke transmits.

The input is the Savitzky-Golay-smoothed stroke (the same filter as the smoothed force of the
equation-error predictor): white stroke noise would reach the simulated force through the
spring as k_s dx (3 N at 3 um and 1 MN/m) although the real rod is smooth.

Cost: a fit repeats the simulation of the whole record.  :func:`simulate_sens` gives the
force's forward sensitivities to the damper-side parameters with one simulation (the fits'
Jacobian, :func:`panto_ros.diagnosis.candidates.jacobian`, instead of one simulation per
parameter), and :class:`SimCache` returns a repeated simulation (same arguments) from memory.

Compiled with numba when it imports (``panto_ros[fast]``); a pure-Python loop otherwise (the
same numbers, about 100x slower).
"""
from __future__ import annotations

import math
import struct
from collections import OrderedDict
from typing import Any

import numpy as np

try:  # pragma: no cover - exercised where numba is installed
    import numba
    _jit = numba.njit(cache=True, nogil=True)
except ImportError:  # pragma: no cover
    numba = None

    def _jit(f):  # type: ignore[no-redef]
        return f

SUBSTEPS = 1
"""BDF2 steps per sample.  The method's error on the spring's lag is of order (h / tau)^2 / 3
with tau = c_s dF_b/dxdot (>= 5 ms for 2 MN/m behind Case 2's C0 of ~9.5 kN s/m): < 1.5 % at
1 kHz with one step; measured on the Maxwell element (``test_diagnose_series``, k_s 0.5-2
MN/m, 4 Hz): 0.02 % of the force amplitude with one step.  Each halving of h doubles the
cost of a simulation, which the fits repeat a few hundred times."""
GRID_STEP = 2.0e-5
"""Spacing [m] of the tables of the law's position dependence (rod orifices of d1 = 0.45 mm:
22 points over one orifice, linear interpolation)."""
GRID_MARGIN = 0.04
"""Margin [m] of those tables beyond the measured stroke range: the spring deflection
c_s F is at most 2e-5 m/N x 2 kN."""

COMP = {'constant': 0, 'tanh': 1, 'min': 2}
MAX_EXPAND = 60
"""Expansions (x4 from 0.1 mm/s) of the bracket of the damper rate before giving up: a
monotone law brackets at a few m/s (< 10 expansions); only a non-monotone damper side (a
trial c_v2 < 0 of the probe, -c_v2 u^2 outgrowing the spring's h' u / c_s) never does."""


@_jit
def _table(xd, g0, dg, At, Bt):  # pragma: no cover - compiled
    """The tables at stroke ``xd`` [m]: (A, B, dA/dx, dB/dx) of their linear interpolation,
    clamped at the ends (slopes 0 there)."""
    s = (xd - g0) / dg
    i = int(math.floor(s))
    inside = True
    if i < 0:
        i, w, inside = 0, 0.0, False
    elif i >= At.size - 1:
        i, w, inside = At.size - 2, 1.0, False
    else:
        w = s - i
    A = At[i] * (1.0 - w) + At[i + 1] * w
    B = Bt[i] * (1.0 - w) + Bt[i + 1] * w
    if not inside:
        return A, B, 0.0, 0.0
    return A, B, (At[i + 1] - At[i]) / dg, (Bt[i + 1] - Bt[i]) / dg


@_jit
def _law_at(u, up, Fx, AC, B, n_e, v_r, kind, F_c, v_t, F_fr, v_eps, c2, c2e,
            c2c):  # pragma: no cover - compiled
    """(F, dF/du) of the damper side at rate u from its position-dependent part at the step's
    start (``Fx`` [N], ``AC`` [N s/m], ``B`` [N s^2/m^2], from :func:`_table`); ``up`` > 0 takes
    the limit u -> 0+ at u = 0, else u -> 0-."""
    pos = u > 0.0 or (u == 0.0 and up > 0.0)
    F = Fx
    dF = 0.0
    if pos:
        if n_e == 1.0:
            F += AC * u
            dF += AC
        elif u > 0.0:
            q = (u / v_r) ** n_e
            F += AC * v_r * q
            dF += AC * n_e * q * v_r / u
        else:
            dF += AC * 1e6         # infinite slope at 0 for n_e < 1: a large finite one
        F += B * u * u
        dF += 2.0 * B * u
        F += c2e * u * u
        dF += 2.0 * c2e * u
    else:
        a = -u
        if kind == 0:
            F -= F_c
        elif kind == 1:
            th = math.tanh(a / v_t)
            F -= F_c * th
            dF += F_c / v_t * (1.0 - th * th)
        else:
            if a < v_t:
                F -= F_c * a / v_t
                dF += F_c / v_t
            else:
                F -= F_c
        F -= c2c * u * u
        dF += 2.0 * c2c * a
    if F_fr != 0.0:
        th = math.tanh(u / v_eps)
        F += F_fr * th
        dF += F_fr / v_eps * (1.0 - th * th)
    F += c2 * u * abs(u)
    dF += 2.0 * c2 * abs(u)
    return F, dF


@_jit
def _solve(u, S0, hb, k, tol, Fx, AC, B, n_e, v_r, kind, F_c, v_t, F_fr, v_eps, c2, c2e,
           c2c):  # pragma: no cover - compiled
    """One BDF2 step's damper rate: the root of g(u) = F_b(u) - S0 + hb u k (module
    docstring) from the last rate ``u``, with ``S0`` [N] the spring force at zero rate,
    ``hb`` [s] the step's weight of u in x_d, ``k`` [N/m] the spring rate; returns (rate
    [m/s], dF_b/du at it [N s/m], moving): ``moving`` False where the damper stalls (u = 0 on
    the law's step, or no bracket)."""
    if u != 0.0:
        # fast path: Newton from the last rate on its side of the step; left for the
        # bracketed solve below if an iterate crosses zero or it does not converge
        side = 1.0 if u > 0.0 else -1.0
        uu = u
        for _ in range(8):
            f1, d1 = _law_at(uu, side, Fx, AC, B, n_e, v_r, kind, F_c, v_t, F_fr, v_eps, c2,
                             c2e, c2c)
            g = f1 - S0 + hb * uu * k
            if abs(g) <= tol:
                return uu, d1, True
            un = uu - g / (d1 + hb * k)
            if un * side <= 0.0:
                break
            uu = un
    fm, _ = _law_at(0.0, -1.0, Fx, AC, B, n_e, v_r, kind, F_c, v_t, F_fr, v_eps, c2, c2e, c2c)
    fp, _ = _law_at(0.0, 1.0, Fx, AC, B, n_e, v_r, kind, F_c, v_t, F_fr, v_eps, c2, c2e, c2c)
    if fm - S0 <= 0.0 <= fp - S0:
        return 0.0, 0.0, False                      # stalled on the law's step
    side = 1.0 if fp - S0 < 0.0 else -1.0
    # bracket [lo, hi] with g(lo) < 0 < g(hi), on the side of the root
    if side > 0.0:
        lo, glo = 0.0, fp - S0
        hi = max(abs(u), 1e-4)
        for _ in range(MAX_EXPAND):
            f1, _ = _law_at(hi, 1.0, Fx, AC, B, n_e, v_r, kind, F_c, v_t, F_fr, v_eps, c2,
                            c2e, c2c)
            ghi = f1 - S0 + hb * hi * k
            if ghi > 0.0:
                break
            lo, glo = hi, ghi
            hi *= 4.0
    else:
        hi, ghi = 0.0, fm - S0
        lo = -max(abs(u), 1e-4)
        for _ in range(MAX_EXPAND):
            f1, _ = _law_at(lo, -1.0, Fx, AC, B, n_e, v_r, kind, F_c, v_t, F_fr, v_eps, c2,
                            c2e, c2c)
            glo = f1 - S0 + hb * lo * k
            if glo < 0.0:
                break
            hi, ghi = lo, glo
            lo *= 4.0
    if not (glo < 0.0 < ghi):
        # no bracket: the damper side is not monotone (a probe c_v2 < 0 outgrows the spring
        # term); the fit's trial point gets a stalled step, a finite force the least squares
        # move away from
        return 0.0, 0.0, False
    uu = u if lo < u < hi else 0.5 * (lo + hi)
    gprev = math.inf
    ill = 0
    for _ in range(60):
        f1, d1 = _law_at(uu, side, Fx, AC, B, n_e, v_r, kind, F_c, v_t, F_fr, v_eps, c2, c2e,
                         c2c)
        g = f1 - S0 + hb * uu * k
        if abs(g) <= tol or hi - lo <= 1e-15:
            return uu, d1, True
        if g > 0.0:
            hi, ghi = uu, g
            if ill == 1:
                glo *= 0.5
            ill = 1
        else:
            lo, glo = uu, g
            if ill == -1:
                ghi *= 0.5
            ill = -1
        un = uu - g / (d1 + hb * k)
        if not (lo < un < hi) or abs(g) > 0.5 * gprev:
            un = (lo * ghi - hi * glo) / (ghi - glo)
            if not (lo < un < hi):
                un = 0.5 * (lo + hi)
        gprev = abs(g)
        uu = un
    _, d1 = _law_at(uu, side, Fx, AC, B, n_e, v_r, kind, F_c, v_t, F_fr, v_eps, c2, c2e, c2c)
    return uu, d1, True


@_jit
def _play(x, h, y0):  # pragma: no cover - compiled
    # the play operator's recursion y_i = clamp(y_(i-1), x_i - h, x_i + h) (Krasnosel'skii)
    y = np.empty(x.size)
    yy = y0
    for i in range(x.size):
        yy = min(max(yy, x[i] - h), x[i] + h)
        y[i] = yy
    return y


def play(x: np.ndarray, gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Backlash (the play operator) of total width ``gap`` [m] between the measured stroke
    ``x`` [m] and the rod behind it: the rod stands while the joint crosses its gap and follows
    at ``x -+ gap / 2`` once the gap is closed.  Returns (rod stroke [m], engaged: True where
    the rod moved over the sample), both full length; the rod starts centred in the gap (the
    first sample's rod stroke is x[0]).  The rate behind the gap is the measured rate where
    engaged, 0 elsewhere (:func:`panto_ros.diagnosis.candidates.predict`).  The probe
    ``dead_band_probe`` (never a cause) is this operator in front of the whole chain."""
    x = np.ascontiguousarray(x, dtype=float)
    h = 0.5 * max(float(gap), 0.0)
    if h <= 0.0:
        return x, np.ones(x.size, dtype=bool)
    y = _play(x, h, float(x[0]))
    eng = np.empty(x.size, dtype=bool)
    eng[0] = False
    eng[1:] = y[1:] != y[:-1]
    return y, eng


SENS = ('c_s', 'C0', 'n_e', 'bcd_level', 'F_const', 'v_t', 'F_fric', 'v_eps', 'c_v2', 'c_v2e',
        'c_v2c', 'F_gas0', 'k_gas')
"""The parameters of :func:`simulate_sens` (its ``sel`` indexes this tuple): those of
:func:`force` that enter :func:`simulate` directly (c_s; C0 as ``C``, F_const as ``F_c``, ...)."""
SENS_N = len(SENS)


@_jit
def simulate_sens(xs, dt, sub, c_s, xd0, C, n_e, v_r, g0, dg, At, Bt, bcd, kind, F_c, v_t,
                  F_fr, v_eps, c2, c2e, c2c, Fg0, kg, sel):  # pragma: no cover - compiled
    """Force [N] of the spring-damper chain (1) driven by the stroke ``xs`` [m] at the sample
    interval ``dt`` [s], ``sub`` BDF2 steps per sample, from the damper stroke ``xd0`` [m]
    (see the module docstring), and its forward sensitivities to the parameters ``sel``
    (indices into :data:`SENS`): (force, shape n; dF/dtheta, shape (n, len(sel))).  Per step
    the implicit equation g(u) = 0 differentiated at its root, du = -(dg/dtheta + dg/dx_d
    dx_d + k dbase) / (dF_b/du + hb k), x_d' = base' + hb du (the position dependence of the
    tables as their linear interpolation's slope); a stalled step (u = 0) moves with the
    spring: x_d' = base'.  The one-sided derivative of the branch each step is on (a
    perturbation that flips a stall is not seen).  With ``sel`` empty it is :func:`simulate`."""
    n = xs.size
    m = sel.size
    out = np.empty(n)
    S = np.zeros((n, m))
    dxd = np.zeros(m)
    dxq = np.zeros(m)
    db = np.zeros(m)
    P = np.zeros(SENS_N)
    want = np.zeros(SENS_N, dtype=np.bool_)
    for j in range(m):
        want[sel[j]] = True
    w_ne = want[2]
    w_fr = want[6] or want[7]
    xd = xd0
    xq = xd0                                        # x_d one step back (BDF2)
    u = 0.0
    out[0] = (xs[0] - xd) / c_s
    h = dt / sub
    k = 1.0 / c_s
    for j in range(m):
        if sel[j] == 0:
            dxd[j] = -out[0]                        # x_d0 = x_0 - c_s F_0
            dxq[j] = dxd[j]
    first = True
    for i in range(1, n):
        for s in range(sub):
            w = (s + 1.0) / sub
            xn = xs[i - 1] * (1.0 - w) + xs[i] * w
            # x_d(n+1) = base + hb u: BDF2 (backward Euler on the first step)
            if first:
                base, hb = xd, h
                for j in range(m):
                    db[j] = dxd[j]
                first = False
            else:
                base, hb = (4.0 * xd - xq) / 3.0, 2.0 * h / 3.0
                for j in range(m):
                    db[j] = (4.0 * dxd[j] - dxq[j]) / 3.0
            xq = xd
            for j in range(m):
                dxq[j] = dxd[j]
            # the position dependence at the step's start, once per step (not per iterate)
            Araw, Braw, dA, dB = _table(xd, g0, dg, At, Bt)
            Fx, AC, B = Fg0 + kg * xd, Araw * C, Braw * bcd
            S0 = (xn - base) * k                    # spring force at u = 0
            tol = 1e-11 * (abs(S0) + F_c + 1.0)
            u, d1, moving = _solve(u, S0, hb, k, tol, Fx, AC, B, n_e, v_r, kind, F_c, v_t,
                                   F_fr, v_eps, c2, c2e, c2c)
            if m > 0 and moving:
                for j in range(SENS_N):
                    P[j] = 0.0
                gx = kg
                if u > 0.0:
                    ext = u if n_e == 1.0 else v_r * (u / v_r) ** n_e
                    gx += C * dA * ext + bcd * dB * u * u
                    P[1] = Araw * ext
                    if w_ne:
                        P[2] = AC * ext * math.log(u / v_r)
                    P[3] = Braw * u * u
                    P[9] = u * u
                else:
                    a = -u
                    if kind == 0:
                        P[4] = -1.0
                    elif kind == 1:
                        th = math.tanh(a / v_t)
                        P[4] = -th
                        P[5] = F_c * (1.0 - th * th) * a / (v_t * v_t)
                    elif a < v_t:
                        P[4] = -a / v_t
                        P[5] = F_c * a / (v_t * v_t)
                    else:
                        P[4] = -1.0
                    P[10] = -u * u
                if w_fr:
                    th = math.tanh(u / v_eps)
                    P[6] = th
                    P[7] = -F_fr * (1.0 - th * th) * u / (v_eps * v_eps)
                P[8] = u * abs(u)
                P[11] = 1.0
                P[12] = xd
                P[0] = (hb * u - (xn - base)) * (-k * k)
                gu = d1 + hb * k
                for j in range(m):
                    dg_ = P[sel[j]] + gx * dxd[j] + k * db[j]
                    dxd[j] = db[j] - hb * dg_ / gu
            else:
                for j in range(m):
                    dxd[j] = db[j]
            xd = base + hb * u
        out[i] = (xs[i] - xd) * k
        for j in range(m):
            S[i, j] = -dxd[j] * k
            if sel[j] == 0:
                S[i, j] += (xs[i] - xd) * (-k * k)
    return out, S


_NO_SENS = np.zeros(0, dtype=np.int64)


def simulate(*args: Any) -> np.ndarray:
    """Force [N] of the spring-damper chain (1) (the arguments of :func:`simulate_sens`
    without ``sel``): :func:`simulate_sens` with no sensitivities."""
    return simulate_sens(*args, _NO_SENS)[0]


class Tables:
    """The law's position dependence as tables over the stroke: extension force
    ``A(x) C v_r (v / v_r)^n_e + bcd_level B(x) v^2`` (``A = 1 - w``, ``B = w k11 (1 + A_f^2 /
    A(x)^2)``: :meth:`panto_ros.diagnosis.forms.Law.hand_over`, the project's covering or the
    ``covering`` form's width w_cov)."""

    def __init__(self, law: Any, x: np.ndarray) -> None:
        self.law = law
        lo = float(np.min(x)) - GRID_MARGIN
        hi = float(np.max(x)) + GRID_MARGIN
        self.g0 = lo
        self.grid = lo + GRID_STEP * np.arange(int(math.ceil((hi - lo) / GRID_STEP)) + 2)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def get(self, w_cov: float) -> tuple[np.ndarray, np.ndarray]:
        key = max(float(w_cov), 0.0)
        if key not in self._cache:
            A, B = self.law.hand_over(self.grid, key)
            A = np.array(A, dtype=float)
            B = np.array(B, dtype=float)
            A.setflags(write=False)         # keyed by identity in SimCache: never changed
            B.setflags(write=False)
            self._cache[key] = (A, B)
        return self._cache[key]


def compression_of(law: Any, family: str, vals: dict[str, float]) -> tuple[int, float]:
    """(kind code, v_t [m/s]) of the compression law of ``family`` (the nominal one: the
    parameter file's ``damper.compression_law``)."""
    if family == 'nominal':
        fam = law.nominal_family
        if fam == 'constant':
            return COMP['constant'], 1.0
        v_t = law.nominal_v_t(vals)
        return COMP['min' if fam == 'min' else 'tanh'], float(v_t)
    if family == 'constant':
        return COMP['constant'], 1.0
    return COMP[family], float(vals['v_t'])


CACHE_SIZE = 32
"""Simulations a :class:`SimCache` keeps (least recently used dropped): one finite-difference
Jacobian of a fit evaluates the point and one column per parameter (up to ~10), and the
columns of the sensor delay and the fluid inertia need the point's simulation."""


class SimCache:
    """The forces of the last :data:`CACHE_SIZE` simulations, keyed on every argument of
    :func:`simulate`: the stroke and table arrays by identity (each entry holds them, so an
    identity cannot be reused while its entry lives, and they are read-only), every scalar by
    its exact IEEE-754 bit pattern.  :func:`simulate` is a pure function of those arguments,
    so a hit returns the very numbers a new simulation would.  Why: the parameters applied
    after the simulation (sensor delay tau_s, fluid inertia m_f,
    :func:`panto_ros.diagnosis.candidates._predict_output_error`) leave every argument
    unchanged, so their finite-difference columns, the delay's grid start and the held-out /
    full-record predictions of a fitted model need no new simulation.  The forces returned
    are read-only."""

    def __init__(self, size: int = CACHE_SIZE) -> None:
        self.size = size
        self.hits = 0
        self.misses = 0
        self._d: OrderedDict[tuple, tuple] = OrderedDict()

    def __call__(self, args: tuple) -> np.ndarray:
        xs, At, Bt = args[0], args[10], args[11]
        scal = args[1:10] + args[12:]
        key = (id(xs), id(At), id(Bt), struct.pack(f'<{len(scal)}d', *scal))
        e = self._d.get(key)
        if e is not None and e[0] is xs and e[1] is At and e[2] is Bt:
            self._d.move_to_end(key)
            self.hits += 1
            return e[3]
        self.misses += 1
        out = simulate(*args)
        out.setflags(write=False)
        self._d[key] = (xs, At, Bt, out)
        if len(self._d) > self.size:
            self._d.popitem(last=False)
        return out


def arguments(law: Any, tables: Tables, family: str, vals: dict[str, float], n_free: bool,
              cover: bool, effects: tuple[str, ...], xs: np.ndarray, dt: float,
              F0: float, sub: int = SUBSTEPS) -> tuple:
    """The arguments of :func:`simulate` for :func:`force` (same parameters)."""
    p = vals
    c_s = max(float(p['c_s']), 1e-12)
    n_e = float(p.get('n_e', 1.0)) if n_free else 1.0
    w_cov = float(p.get('w_cov', 0.0)) if cover else 0.0
    At, Bt = tables.get(w_cov)
    kind, v_t = compression_of(law, family, p)
    F_fr = float(p['F_fric']) if 'coulomb_friction' in effects else 0.0
    v_eps = float(p.get('v_eps', 1e-3))
    c2 = float(p['c_v2']) if 'velocity_squared_probe' in effects else 0.0
    sp = 'velocity_squared_split_probe' in effects
    c2e = float(p['c_v2e']) if sp else 0.0
    c2c = float(p['c_v2c']) if sp else 0.0
    gas = 'gas_spring' in effects
    Fg0 = float(p['F_gas0']) if gas else 0.0
    kg = float(p['k_gas']) if gas else 0.0
    return (np.ascontiguousarray(xs, dtype=float), float(dt), int(sub), c_s,
            float(xs[0]) - c_s * float(F0), float(p['C0']), n_e, law.v_r, tables.g0,
            GRID_STEP, At, Bt, float(p['bcd_level']), kind, float(p['F_const']),
            max(v_t, 1e-9), F_fr, max(v_eps, 1e-9), c2, c2e, c2c, Fg0, kg)


def force(law: Any, tables: Tables, family: str, vals: dict[str, float], n_free: bool,
          cover: bool, effects: tuple[str, ...], xs: np.ndarray, dt: float,
          F0: float, sub: int = SUBSTEPS, cache: SimCache | None = None) -> np.ndarray:
    """Simulated force [N] at every sample of the smoothed stroke ``xs`` (full record), for the
    baseline form and the damper-side effects (friction, gas spring, the probes) of a model
    with ``series_compliance``; ``F0`` [N] the measured force at the start (initial spring
    deflection c_s F0).  With a ``cache`` (:class:`SimCache`; ``xs`` must then not be changed
    afterwards) the result may be a cached, read-only array."""
    args = arguments(law, tables, family, vals, n_free, cover, effects, xs, dt, F0, sub)
    return simulate(*args) if cache is None else cache(args)
