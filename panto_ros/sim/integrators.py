"""Fixed-step explicit integrators for small ODE systems held as tuples.

``ode3`` is the Bogacki-Shampine 3(2) pair used without its error estimate, as Simulink's
fixed-step ``ode3`` that the paper used (1 ms): three derivative evaluations per step
(the fourth, FSAL stage only serves the error estimate of the variable-step version).
``rk4`` is the classical fourth-order method; ``euler`` is first order (for tests of order).

Each method is a function ``step(f, t, y, h) -> y_next`` with ``f(t, y) -> dy``; ``y`` and
``dy`` are tuples of floats.  Tuples rather than numpy arrays: for a 4-state system numpy's
per-call overhead exceeds the arithmetic by far.
"""
from __future__ import annotations

from typing import Callable

Deriv = Callable[[float, tuple], tuple]


def euler(f: Deriv, t: float, y: tuple, h: float) -> tuple:
    """Explicit Euler step (order 1)."""
    k1 = f(t, y)
    return tuple(a + h * b for a, b in zip(y, k1))


def ode3(f: Deriv, t: float, y: tuple, h: float) -> tuple:
    """Bogacki-Shampine step (order 3), Simulink ode3 tableau.

    c = (0, 1/2, 3/4); a21 = 1/2, a32 = 3/4; b = (2/9, 1/3, 4/9).
    """
    k1 = f(t, y)
    k2 = f(t + 0.5 * h, tuple(a + 0.5 * h * b for a, b in zip(y, k1)))
    k3 = f(t + 0.75 * h, tuple(a + 0.75 * h * b for a, b in zip(y, k2)))
    h9 = h / 9.0
    return tuple(a + h9 * (2.0 * b + 3.0 * c + 4.0 * d) for a, b, c, d in zip(y, k1, k2, k3))


def rk4(f: Deriv, t: float, y: tuple, h: float) -> tuple:
    """Classical Runge-Kutta step (order 4)."""
    hh = 0.5 * h
    k1 = f(t, y)
    k2 = f(t + hh, tuple(a + hh * b for a, b in zip(y, k1)))
    k3 = f(t + hh, tuple(a + hh * b for a, b in zip(y, k2)))
    k4 = f(t + h, tuple(a + h * b for a, b in zip(y, k3)))
    h6 = h / 6.0
    return tuple(a + h6 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4))


METHODS: dict[str, Callable[[Deriv, float, tuple, float], tuple]] = {
    'ode3': ode3, 'rk4': rk4, 'euler': euler,
}
"""Fixed-step methods by name; ORDER gives their order of accuracy."""
ORDER = {'ode3': 3, 'rk4': 4, 'euler': 1}
