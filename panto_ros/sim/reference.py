"""Reference solution of the monolithic model with scipy's ``solve_ivp``.

The damper and the catenary stiffness are evaluated inside the right-hand side (no sampling),
with the exact kinematics (no table), so this is the independent yardstick for the fixed-step
stepper: its integration error (ODE3 at 1 ms) and its sampling error (inputs held per step).
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from panto_ros.model.damper import DamperModel, make_damper
from panto_ros.model.pantograph import Pantograph
from panto_ros.sim.scenarios import Setup


def run_reference(setup: Setup, damper: DamperModel | str | None = None, *, t_eval: Any = None,
                  method: str = 'DOP853', rtol: float = 1e-10, atol: float = 1e-12,
                  max_step: float = np.inf, exact: bool = True) -> dict[str, Any]:
    """Integrate the scenario with ``solve_ivp``.

    Returns a dict with 't', 'y' (shape (4, n)), 'F_c', 'wall_time' and the solver's 'nfev'.
    """
    dm = damper if isinstance(damper, DamperModel) else make_damper(damper, setup.params)
    if dm.stateful:
        raise ValueError('the reference solver needs a stateless damper model')
    m0 = setup.model
    model = Pantograph(setup.params, y_c=m0.y_c, speed=m0.speed, command=m0.command,
                       F_ext=m0.F_ext, dy_c=m0.dy_c, table=not exact)
    s0 = setup.params.damper.s0
    k_c = setup.catenary.k_c
    temp = setup.temperature_c
    force = dm.force

    def f(t: float, y: np.ndarray) -> list:
        yy = (y[0], y[1], y[2], y[3])
        s, s_dot = model.damper_kinematics(yy)
        return list(model.rhs(t, yy, force(s - s0, s_dot, temp), k_c(t)))

    if t_eval is None:
        t_eval = np.arange(int(round(setup.duration / 1e-3)) + 1) * 1e-3
    t_wall = time.perf_counter()
    sol = solve_ivp(f, (0.0, float(t_eval[-1])), list(setup.y0), method=method, t_eval=t_eval,
                    rtol=rtol, atol=atol, max_step=max_step)
    wall = time.perf_counter() - t_wall
    if not sol.success:
        raise RuntimeError(f'reference solver failed: {sol.message}')
    F_c = np.array([model.contact_force(t, yh, k_c(t)) for t, yh in zip(sol.t, sol.y[2])])
    return {'t': sol.t, 'y': sol.y, 'F_c': F_c, 'wall_time': wall, 'nfev': sol.nfev}
