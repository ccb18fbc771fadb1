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

SERIES_COLUMNS = len(SAMPLE_FIELDS) + 1
"""float64 columns a run's series holds: the stepper's samples plus 'x' ('x_dot' is a view of
's_dot')."""
SERIES_BYTES_PER_STEP = 8 * SERIES_COLUMNS
"""Memory a run holds per step [B]: float64 columns, filled in place (no per-row objects).
The list of per-step tuples it replaced held about 650 B per step."""
CHUNK_STEPS = 4096
"""Steps collected as tuples before they are copied into the preallocated series [-]."""


def series_bytes(duration: float, h: float) -> int:
    """Memory [B] the series of a run of ``duration`` [s] at step ``h`` [s] needs."""
    return int(round(duration / h)) * SERIES_BYTES_PER_STEP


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


COUPLINGS = ('auto', 'sampled', 'internal')
"""Coupling of the damper and catenary to the stepper (:func:`run`)."""
INTERNAL_SCENARIOS = ('raising', 'lowering')
"""Metric sets that ``coupling='auto'`` runs with the ``internal`` coupling: the damper is stiff
in the shielding zone and E strikes the base stop; measured in the README ("Accurate steps")."""
EVENT_SUBSTEPS = 8
"""Sub-steps of a step in which E may touch or leave the base stop (internal coupling): the
stop's damping force jumps there, which makes a fixed step first-order accurate."""


def resolve_coupling(coupling: str | None, setup: Setup, model: DamperModel) -> str:
    """The coupling a run uses: ``auto`` (or None) is ``internal`` for raising and lowering with a
    stateless damper, else ``sampled`` (the 1 kHz zero-order hold of sim_node and a bench)."""
    c = 'auto' if coupling is None else coupling
    if c not in COUPLINGS:
        raise ValueError(f'coupling {coupling!r}; valid: {", ".join(COUPLINGS)}')
    if c == 'auto':
        return ('internal' if setup.scenario.metrics in INTERNAL_SCENARIOS and not model.stateful
                else 'sampled')
    if c == 'internal' and model.stateful:
        raise ValueError(f'coupling internal needs a stateless damper; {model.name!r} has state '
                         '(use sampled)')
    return c


def run(setup: Setup, damper: DamperModel | str | None = None, *, h: float = 1e-3,
        method: str = 'ode3', coupling: str | None = 'auto', case: int | None = None,
        substeps: int = EVENT_SUBSTEPS) -> RunResult:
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
        'sampled' (inputs held per step: the co-simulation, equal to the node graph in lockstep),
        'internal' (damper and k_c evaluated at every stage; the monolithic model) or 'auto'
        (default: :func:`resolve_coupling`).
    substeps : int
        With 'internal': sub-steps of a step in which E may touch or leave the base stop
        (1 = none).
    """
    model = make_damper(damper, setup.params, case=case) if not isinstance(damper, DamperModel) else damper
    coupling = resolve_coupling(coupling, setup, model)
    if not (isinstance(substeps, int) and substeps >= 1):
        raise ValueError(f'substeps {substeps!r} must be an integer >= 1')
    model.reset()
    stepper = CoupledStepper(setup.model, setup.y0, h=h, method=method)
    n_steps = int(round(setup.duration / h))
    cat = setup.catenary
    temp = setup.temperature_c
    data = np.empty((n_steps, len(SAMPLE_FIELDS)), dtype=float)   # preallocated: fails early
    rows: list[tuple] = []
    append = rows.append
    filled = 0

    def flush() -> None:
        nonlocal filled
        if rows:
            data[filled:filled + len(rows)] = rows
            filled += len(rows)
            rows.clear()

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
                if len(rows) >= CHUNK_STEPS:
                    flush()
        else:                                   # stateless: the force law directly
            force = model.force
            for n in range(n_steps):
                t = t0 + n * h
                _, _, x, x_dot = kin()
                append(step(force(x, x_dot, temp), k_c(t)))
                if len(rows) >= CHUNK_STEPS:
                    flush()
    else:
        k_c_fn = cat.k_c_function()
        y_stop = setup.params.base_stop.y_stop
        i_ye, i_ve = SAMPLE_FIELDS.index('y_e'), SAMPLE_FIELDS.index('y_e_dot')
        row = None
        for _ in range(n_steps):
            # E within 0.1 mm plus three steps of travel of the stop (from the last row)
            if (substeps > 1 and row is not None
                    and abs(row[i_ye] - y_stop) < 1e-4 + 3.0 * h * abs(row[i_ve])):
                row = stepper.step_substeps(model, k_c_fn, substeps, temp)
            else:
                row = stepper.step_internal(model, k_c_fn, temp)
            append(row)
            if len(rows) >= CHUNK_STEPS:
                flush()
    flush()
    wall = time.perf_counter() - t_wall
    series = {name: data[:, i] for i, name in enumerate(SAMPLE_FIELDS)}
    s0 = setup.params.damper.s0
    series['x'] = series['s'] - s0
    series['x_dot'] = series['s_dot']
    return RunResult(series, setup, model, h, method, coupling, wall)
