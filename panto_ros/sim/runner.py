"""The embedded runner: the whole coupled system in one process, no ROS, no DDS.

It is one host of :class:`~panto_ros.sim.stepper.CoupledStepper` (sim_node is another): per step
it reads the damper kinematics, asks the damper model for F_d and the catenary for k_c, and
steps -- exactly what sim_node does with the damper and catenary nodes in lockstep.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from panto_ros.model.damper import DamperModel, make_damper
from panto_ros.sim.scenarios import Setup
from panto_ros.sim.stepper import SAMPLE_FIELDS, CoupledStepper


@dataclass
class RunResult:
    """Time series of one run (arrays keyed by :data:`SAMPLE_FIELDS` plus 'x', 'x_dot')."""

    series: dict[str, np.ndarray]
    setup: Setup
    damper: DamperModel
    h: float
    method: str
    coupling: str
    wall_time: float
    meta: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.series[key]


def run(setup: Setup, damper: DamperModel | str | None = None, *, h: float = 1e-3,
        method: str = 'ode3', coupling: str = 'sampled', case: int | None = None) -> RunResult:
    """Run a scenario set-up to its duration.

    Parameters
    ----------
    setup : Setup
        From :func:`panto_ros.sim.scenarios.build`.
    damper : DamperModel or str, optional
        Model instance or name; default the parameter file's model and case.
    h : float
        Step [s].
    method : str
        Integrator ('ode3', 'rk4', 'euler').
    coupling : str
        'sampled' (inputs held per step: the co-simulation, equal to the node graph in lockstep)
        or 'internal' (damper and k_c evaluated at every stage; the monolithic model).
    """
    if coupling not in ('sampled', 'internal'):
        raise ValueError(f'coupling {coupling!r}; valid: sampled, internal')
    model = make_damper(damper, setup.params, case=case) if not isinstance(damper, DamperModel) else damper
    model.reset()
    stepper = CoupledStepper(setup.model, setup.y0, h=h, method=method)
    n_steps = int(round(setup.duration / h))
    cat = setup.catenary
    temp = setup.temperature_c
    rows = []
    append = rows.append
    t_wall = time.perf_counter()
    if coupling == 'sampled':
        kin = stepper.damper_kinematics
        step = stepper.step
        k_c = cat.k_c_function()
        h, t0 = stepper.h, stepper.t0
        if model.stateful:
            dstep = model.step
            for n in range(n_steps):
                t = t0 + n * h
                _, _, x, x_dot = kin()
                append(step(dstep(t, x, x_dot, temp), k_c(t)))
        else:                                   # stateless: the force law directly
            force = model.force
            for n in range(n_steps):
                t = t0 + n * h
                _, _, x, x_dot = kin()
                append(step(force(x, x_dot, temp), k_c(t)))
    else:
        k_c_fn = cat.k_c_function()
        for _ in range(n_steps):
            append(stepper.step_internal(model, k_c_fn, temp))
    wall = time.perf_counter() - t_wall
    arr = np.array(rows, dtype=float)
    series = {name: arr[:, i] for i, name in enumerate(SAMPLE_FIELDS)}
    s0 = setup.params.damper.s0
    series['x'] = series['s'] - s0
    series['x_dot'] = series['s_dot']
    return RunResult(series, setup, model, h, method, coupling, wall)
