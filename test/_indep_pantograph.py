"""Independent pantograph-catenary simulator: test data that panto_ros's model did not write.

Imports nothing from ``panto_ros`` (``test_diagnose_pantograph_indep`` checks it with ``ast``).
It writes the ``runs.yaml`` + one CSV per run that ``panto diagnose --level pantograph`` reads
(columns ``t`` [s], ``speed_kmh``, ``contact_force`` [N], ``collector_height`` [m]; t = 0 is the
raise/lower command, operating runs start in static contact at a support).

Model (written from the physics, not from the paper's Eqs. 5-23)
---------------------------------------------------------------
A lumped two-mass model in the vertical direction:

* **framework** reduced to joint E (height ``y_f``), equivalent mass ``m_f(y_f)`` varying
  linearly with height from 3.54 kg folded (0.17 m) to 5.0 kg at operating height (1.629 m).
  Its Lagrange equation is ``m_f a + m_f'(y) v^2 / 2 = F``. Forces: the uplift
  ``lambda(t) F_act`` (``F_act = F_u + m_h g + W_f``, so every static equilibrium in contact
  has ``F_c = F_u``), the reflected framework weight ``W_f``, the head suspension, the damper
  reflected to E with a ratio ``r(y)`` rising linearly from ``R_FOLD r`` folded to ``r`` at
  operating height (compression when rising: ``min(F_const r, C0 r^2 v)``; extension:
  ``C0 r^2 |v|``, six times that below E = 0.6 m for the b-c-d orifices), an optional hinge friction moment reflected to E, the rest stop
  (``k_stop`` spring, preloaded to rest at 0.17 m).
* **pan head** (collector height ``y_h``): ``m_h`` on ``k_h``, ``c_h`` above E, with its
  unloaded length such that it sits 0.100 m above E unloaded and 0.090 m at 70 N.
* **unilateral contact** ``F_c = max(0, k(x) (y_h - y_w))`` with the wire's rest height
  ``y_w`` placed so the collector rests at 1.719 m under 70 N at a support, and a catenary
  stiffness ``k(x = v t)`` of this file's own form (:class:`Line`): a span term and a dropper
  term, each the zero-mean parabola ``1 - 6 xi (1 - xi)`` of the position ``xi`` within the
  span / dropper bay (stiffest at the support or dropper, softest mid-bay); or the "model
  line", the Fourier form whose numbers equal the paper's printed Eq. 23 values.
* effects: actuator lag (first order ``tau`` with dead time on the command), aerodynamic uplift
  ``c2 v^2`` [N, v in km/h] on the head, Coulomb hinge friction ``M / (dy_E/dalpha)`` smoothed
  as ``v / sqrt(v^2 + v_e^2)``.
* sensors: Gaussian noise low-passed at 100 Hz (one-pole), quantised (0.1 N, 0.1 mm).
* integration: classical RK4 at 1 ms (the contact and stop kinks make it first order there,
  far below the sensor noise), sampled at 200 Hz.

Why a lumped model is a fair independent truth
-----------------------------------------------
The diagnosis compares the data with panto_ros's four-bar multibody model. At the operating
point, the four-bar's small-motion dynamics at the head is that of a two-mass system; the
numbers below are chosen so this lumped system reproduces the facts published for panto_ros's
parameter set (/work/shared/reference/parameters.md §4, §6) -- not taken from its code:

* static contact force ``F_c = F_u`` (exact by construction of ``F_act``);
* modes on k0 = 3684.5 N/m: 2.637 Hz and 8.13 Hz vs 2.645 and 8.15 Hz (within 0.3 %), from
  ``m_f = 5.0 kg`` with the head's 7.2 kg / 7000 N/m / 10 N s/m; equivalent mass at the head
  12.2 kg vs "about 12 kg" (2 %);
* equivalent head damping of Case 2 ``c_eq = C0 r^2`` = 67.5 N s/m vs 66 (2 %), with
  ``r = 78 / 927.7`` = 0.0841, the ratio of Case 1's F_const reflected to the head (§6);
  ``F_sat = F_const r`` (40 N for Case 2);
* folded frame on the stop: 3.54 kg at E on 19000 N/m (§6, the impact frequencies).

Three constants are calibrated to published facts rather than derived: ``R_FOLD`` = 0.5 to
the first contact of Case 2's raising, 0.8 s (§6; this model: 0.78 s), and ``W_f`` = 40 N with
the b-c-d factor to the lowering's course. Measured against panto_ros's own nominal output
(``panto synth --level pantograph --effect none --noise 0``, done once while writing this file,
not used by the tests): operating at 200 km/h on the model line 0.11 N RMS difference in contact
force (its standard deviation 10.1 N) and 0.1 mm in height; raising 35 N RMS in force (the
impacts at first contact differ) and 18 mm in height; lowering 46 mm RMS in height.

What it does *not* match: the four-bar's height-dependent damper ratio and weight moment
(raising and lowering follow them only roughly: ``W_f`` and the single ``r`` are estimates),
the b-c-d orifice region near the bottom of the stroke, and the head's pitch. So raising and
lowering runs carry a model-structure error by design, and operating runs on the model line are
the near-exact case. That is the point: a diagnosis that only works on its own model's output
is not tested here.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace

import numpy as np

G = 9.81                      # m/s^2
M_H, K_H, C_H = 7.2, 7000.0, 10.0   # head: parameters.md §4 (D)
M_F_OP, M_F_FOLD = 5.0, 3.54        # frame equivalent at E [kg]: modes 2.645/8.15 Hz; §6 stop
Y_E_FOLD, Y_E_OP = 0.17, 1.629      # E heights [m] (paper: folded / operating)
Y_COLL_OP = 1.719                   # collector operating height [m] (paper)
L_H = 0.09 + (70.0 + M_H * G) / K_H  # head unloaded length above E [m]
K_STOP = 19000.0                    # stop at E [N/m] (§6)
R_DAMP = 78.0 / 927.7               # damper ratio reflected to E (§6, Case 1 F_const -> 78 N)
DYE_DALPHA = (Y_E_OP - Y_E_FOLD) / math.radians(28.6 - 4.0)   # m/rad, mean over the stroke
W_F = 40.0                          # reflected framework weight [N] (calibrated below)
R_FOLD = 0.5                        # damper ratio r folded / at operating height (calibrated below)
BCD_Y, BCD_FACTOR = 0.6, 6.0        # extension damping x6 below E = 0.6 m (b-c-d; calibrated below)
V_E = 1e-3                          # friction smoothing [m/s]
CASES = {1: (15570.0, 927.7), 2: (9500.0, 480.0), 3: (4000.0, 31.0)}   # C0, F_const (paper)
H = 1e-3                            # RK4 step [s]
RATE = 200.0                        # sample rate [Hz]
NOISE = {'contact_force': (1.0, 0.1), 'collector_height': (0.5e-3, 1e-4)}   # sigma, LSB
BANDWIDTH = 100.0                   # sensor bandwidth [Hz]


@dataclass(frozen=True)
class Line:
    """A catenary's stiffness along the line.

    ``form='model'``: ``k = K0 + Kc cos u + Kcc cos^2 u + Kd cos w`` (u = 2 pi x / span,
    w = 2 pi x / bay) with the numbers of the paper's printed Eq. 23 values (k0 3684.5,
    a1..a5 0.4665, 0.0832, 0.2603, -0.2801, -0.3364, span 65 m, bay 65/6 m) collected by hand.
    ``form='parabola'``: ``k = k_mean (1 + a_span P(x/span) + a_drop P(x/bay))`` with
    ``P(s) = 1 - 6 xi (1 - xi)``, ``xi = s mod 1`` (zero mean, 1 at a support, -0.5 mid-bay).
    """

    form: str = 'model'
    k_mean: float = 3000.0
    a_span: float = 0.3
    a_drop: float = 0.1
    span: float = 65.0
    bay: float = 65.0 / 6.0

    def k(self, x: float) -> float:
        """Stiffness [N/m] at position x [m]."""
        if self.form == 'model':
            k0 = 3684.5
            a1, a2, a3, a4, a5 = 0.4665, 0.0832, 0.2603, -0.2801, -0.3364
            u = 2.0 * math.pi * x / self.span
            w = 2.0 * math.pi * x / self.bay
            cu = math.cos(u)
            return k0 * (1.0 + 0.5 * a4 + 0.5 * a5 + (a1 + 0.5 * a4) * cu + a3 * cu * cu
                         + (a2 + 0.5 * a5) * math.cos(w))
        xi = (x / self.span) % 1.0
        eta = (x / self.bay) % 1.0
        return self.k_mean * (1.0 + self.a_span * (1.0 - 6.0 * xi * (1.0 - xi))
                              + self.a_drop * (1.0 - 6.0 * eta * (1.0 - eta)))


LINES = {
    'model': Line('model'),
    # unlike Eq. 23: its mean is 2549 N/m, span amplitude (support - mid) ~ 3300 N/m
    'soft_varied': Line('parabola', 2200.0, 0.45, 0.15, 50.0, 50.0 / 5.0),
    'stiff_uniform': Line('parabola', 6000.0, 0.08, 0.03, 65.0, 65.0 / 6.0),
    'stiff_65': Line('parabola', 4500.0, 0.2, 0.06, 65.0, 65.0 / 6.0),
}
"""Lines: the model's own (clean), and three that differ from Eq. 23's defaults."""


@dataclass(frozen=True)
class Truth:
    """Everything the generator simulates (SI; aero_c2 in N/(km/h)^2)."""

    F_u: float = 70.0
    case: int = 2
    C0_factor: float = 1.0
    F_const_factor: float = 1.0
    tau: float = 0.0
    dead_time: float = 0.0
    aero_c2: float = 0.0
    hinge_friction: float = 0.0     # N m at O
    line: Line = field(default_factory=Line)


def _lowpass_noise(n: int, sigma: float, rng: np.random.Generator) -> np.ndarray:
    a = math.exp(-2.0 * math.pi * BANDWIDTH / RATE)
    e = rng.normal(0.0, 1.0, n)
    y = np.empty(n)
    acc = 0.0
    for i in range(n):
        acc = a * acc + (1.0 - a) * e[i]
        y[i] = acc
    return sigma * y / math.sqrt((1.0 - a) / (1.0 + a))


def simulate(tr: Truth, scenario: str, speed_kmh: float, duration: float) -> dict[str, np.ndarray]:
    """Noise-free t, contact_force, collector_height of one run."""
    C0, F_const = CASES[tr.case]
    C0 *= tr.C0_factor
    F_const *= tr.F_const_factor
    F_act = tr.F_u + M_H * G + W_F
    v = speed_kmh / 3.6
    line = tr.line
    y_w = Y_COLL_OP - 70.0 / line.k(0.0)       # wire rest height: 1.719 m under 70 N at x = 0
    dm = (M_F_OP - M_F_FOLD) / (Y_E_OP - Y_E_FOLD)
    y_stop0 = Y_E_FOLD + (W_F + M_H * G) / K_STOP
    f_fric = tr.hinge_friction / DYE_DALPHA
    f_aero = tr.aero_c2 * speed_kmh ** 2
    lev0, lev1 = {'raising': (0.0, 1.0), 'lowering': (1.0, 0.0), 'operating': (1.0, 1.0)}[scenario]

    def mass(y: float) -> float:
        return M_F_FOLD + dm * min(max(y - Y_E_FOLD, 0.0), 2.0)

    def rhs(t: float, s: tuple) -> tuple:
        yf, vf, yh, vh, lam = s
        cmd = lev1 if t >= tr.dead_time else lev0
        dlam = (cmd - lam) / tr.tau if tr.tau > 0 else 0.0
        level = lam if tr.tau > 0 else cmd
        Fs = K_H * (yf + L_H - yh) + C_H * (vf - vh)
        Fc = max(0.0, line.k(v * t) * (yh - y_w))
        frac = min(max((yf - Y_E_FOLD) / (Y_E_OP - Y_E_FOLD), 0.0), 1.0)
        r = R_DAMP * (R_FOLD + (1.0 - R_FOLD) * frac)
        if vf > 0:
            Fd = min(F_const * r, C0 * r * r * vf)
        else:
            Fd = C0 * r * r * vf * (BCD_FACTOR if yf < BCD_Y else 1.0)
        Fst = max(0.0, K_STOP * (y_stop0 - yf))
        Ff = f_fric * vf / math.sqrt(vf * vf + V_E * V_E)
        m = mass(yf)
        af = (level * F_act - W_F - Fs - Fd - Ff + Fst - 0.5 * dm * vf * vf) / m
        ah = (Fs - M_H * G - Fc + f_aero) / M_H
        return (vf, af, vh, ah, dlam)

    if scenario == 'raising':
        yf = Y_E_FOLD
        yh = yf + L_H - M_H * G / K_H
    else:
        # static: the suspension carries F_u + m_h g, the wire F_c = F_u + aero
        yh = y_w + (tr.F_u + f_aero) / line.k(0.0)
        yf = yh - L_H + (tr.F_u + M_H * G) / K_H
    s = (yf, 0.0, yh, 0.0, lev0)
    n_out = int(round(duration * RATE))
    per = int(round(1.0 / (RATE * H)))
    out_F, out_y = np.empty(n_out), np.empty(n_out)
    t = 0.0
    h2, h6 = 0.5 * H, H / 6.0
    for i in range(n_out):
        out_F[i] = max(0.0, line.k(v * t) * (s[2] - y_w))
        out_y[i] = s[2]
        for _ in range(per):          # classical RK4 on plain floats (5 states)
            k1 = rhs(t, s)
            k2 = rhs(t + h2, tuple(a + h2 * b for a, b in zip(s, k1)))
            k3 = rhs(t + h2, tuple(a + h2 * b for a, b in zip(s, k2)))
            k4 = rhs(t + H, tuple(a + H * b for a, b in zip(s, k3)))
            s = tuple(a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                      for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4))
            t += H
    return {'t': np.arange(n_out) / RATE, 'contact_force': out_F, 'collector_height': out_y}


RUN_SET = (('raising', 0.0, 6.0), ('operating', 200.0, 5.0), ('operating', 120.0, 5.0),
           ('lowering', 0.0, 4.0))
"""(scenario, speed [km/h], duration [s]) of a set: one raising, two speeds, one lowering."""


def write_set(tr: Truth, out_dir: str, seed: int, noise: float = 1.0,
              runs: tuple = RUN_SET) -> str:
    """Simulate ``runs`` with ``tr``, add sensor noise (seeded), write CSVs + runs.yaml."""
    import yaml
    os.makedirs(out_dir, exist_ok=True)
    rng = np.random.default_rng(seed)
    index = []
    for k, (sc, v, dur) in enumerate(runs):
        r = simulate(tr, sc, v, dur)
        cols = [r['t'], np.full(r['t'].size, float(v))]
        for name in ('contact_force', 'collector_height'):
            sigma, lsb = NOISE[name]
            y = r[name] + _lowpass_noise(r['t'].size, noise * sigma, rng)
            cols.append(np.round(y / lsb) * lsb)
        fname = f'run_{k}_{sc}_{v:g}kmh.csv'
        np.savetxt(os.path.join(out_dir, fname), np.column_stack(cols), delimiter=',',
                   header='t,speed_kmh,contact_force,collector_height', comments='',
                   fmt=['%.6f', '%.3f', '%.2f', '%.5f'])
        index.append({'file': fname, 'scenario': sc, 'speed_kmh': float(v), 'duration_s': dur})
    doc = {'kind': 'panto_ros/pantograph_runs', 'version': 1,
           'units': {'t': 's', 'speed_kmh': 'km/h', 'contact_force': 'N', 'collector_height': 'm'},
           'runs': index}
    with open(os.path.join(out_dir, 'runs.yaml'), 'w', encoding='utf-8') as fh:
        yaml.safe_dump(doc, fh, sort_keys=False)
    return os.path.join(out_dir, 'runs.yaml')


EFFECTS = {'actuator_lag': {'tau': 1.0, 'dead_time': 0.3},
           'aero_uplift': {'aero_c2': 0.00095},
           'hinge_friction': {'hinge_friction': 15.0}}
"""Typical sizes (parameters.md §5, §3)."""


def truth_for(effect: str | None = None, scale: float = 1.0, line: str = 'model',
              **mismatch: float) -> Truth:
    """A Truth with an effect at ``scale`` x its typical size, a line and mismatches.

    ``effect`` may name several effects joined by ``+`` (``'actuator_lag+aero_uplift'``), all
    at ``scale``."""
    tr = replace(Truth(), line=LINES[line], **mismatch)
    for name in (effect.split('+') if effect else ()):
        tr = replace(tr, **{k: v * scale for k, v in EFFECTS[name].items()})
    return tr
