"""Fixed-step classical Runge-Kutta (RK4); knows nothing of the state layout."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Derivative = Callable[[float, np.ndarray], np.ndarray]


def rk4_step(f: Derivative, t: float, y: np.ndarray, dt: float,
             k1: np.ndarray | None = None) -> np.ndarray:
    """Advance ``y`` from ``t`` to ``t + dt`` with one RK4 step of ``dy/dt = f(t, y)``.

    ``k1`` may be passed when ``f(t, y)`` was already evaluated (e.g. with diagnostics).
    """
    if k1 is None:
        k1 = f(t, y)
    k2 = f(t + 0.5 * dt, y + 0.5 * dt * k1)
    k3 = f(t + 0.5 * dt, y + 0.5 * dt * k2)
    k4 = f(t + dt, y + dt * k3)
    return y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
