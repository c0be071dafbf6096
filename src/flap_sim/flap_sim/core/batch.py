"""Fast batch engine: the reference model compiled with numba, SIMD over the population.

``evaluate_batch`` runs the population-lane kernel (``lanes.py``): LANES individuals per worker
advanced together in SIMD, workers in parallel threads, lanes refilled as individuals finish
and shared round robin while individuals wait.
Trajectories (``record_every`` > 0), populations under ``MIN_LANE_POPULATION`` (idle lanes would
cost as much as busy ones) and ``kernel='scalar'`` run the scalar kernel (``scalar_kernel.py``:
libm transcendentals, one individual per thread). Both give the reference's results to ~1e-12
relative; the choice depends on the population only, never on the thread count.
"""

from __future__ import annotations

import math
import os
import time

import numba
import numpy as np

from flap_sim.core.aircraft import Aircraft
from flap_sim.core.dynamics import model_params
from flap_sim.core.evaluation import (
    RAW_SIZE,
    in_box,
    outside_box_result,
    result_from_raw,
    window_steps,
)
from flap_sim.core.kernel_layout import C_IT, N_TRAJ, model_arrays
from flap_sim.core.lanes import LANES, fly_lanes
from flap_sim.core.protocol import EvaluationProtocol, EvaluationResult
from flap_sim.core.reference import DEFAULT_PROTOCOL
from flap_sim.core.scalar_kernel import fly_batch_scalar
from flap_sim.core.simulator import initial_alpha_rad

KERNELS = ('lanes', 'scalar')

#: Arithmetic of the lane kernel: 'mixed' (per-strip aerodynamics in float32, state and
#: everything else float64; the default, chosen by the criterion of ``convergence.py``) or
#: 'float64' (everything double; agrees with the numpy reference to ~1e-12).
PRECISIONS = ('mixed', 'float64')
DEFAULT_PRECISION = 'mixed'


#: Fewest individuals per lane-kernel worker (idle lanes cost as much as busy ones). Small
#: populations still run on the lane kernel: its result for a gait does not depend on which
#: lane, worker or batch it runs in, so the same gait gives the same bits whatever the batch
#: size or chunking (the ROS backend's chunks then match the local backend exactly); the
#: scalar kernel agrees with it only to ~1e-16.
MIN_LANE_POPULATION = LANES // 2


def _workers(n_active: int, threads: int) -> int:
    """Lane-kernel workers: one per thread, but none with fewer than LANES / 2 individuals."""
    return max(1, min(threads, n_active // MIN_LANE_POPULATION))


def population_array(genes: np.ndarray) -> np.ndarray:
    """``genes`` as a contiguous float64 (N, 8) array; one gait (8,) becomes (1, 8).

    Anything else is refused with its shape named (never reshaped: an (8, 7) array is not
    seven gaits).
    """
    g = np.asarray(genes, dtype=np.float64)
    if g.ndim == 1 and g.shape[0] == 8:
        g = g[None, :]
    if g.ndim != 2 or g.shape[1] != 8:
        raise ValueError(f'genes must be an (N, 8) array of gaits (GENE_NAMES order), '
                         f'got shape {tuple(np.shape(genes))}')
    return np.ascontiguousarray(g)


def fly_batch(genes: np.ndarray, protocol: EvaluationProtocol = DEFAULT_PROTOCOL,
              aircraft: Aircraft | None = None, threads: int | None = None,
              record_every: int = 0, kernel: str = 'lanes', precision: str | None = None,
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fly a population; return (raw records (N, RAW_SIZE), active mask, trajectories).

    Rows of inactive individuals (outside the box) are zeros. Trajectories (N, rows,
    ``TRAJECTORY_COLUMNS``) are filled only when ``record_every`` > 0 (scalar kernel).
    ``kernel``: 'lanes' (SIMD over the population, default) or 'scalar' (float64 only).
    ``precision``: one of ``PRECISIONS`` (None: ``DEFAULT_PRECISION``).
    """
    if kernel not in KERNELS:
        raise ValueError(f'kernel={kernel!r} not one of {", ".join(KERNELS)}')
    precision = DEFAULT_PRECISION if precision is None else precision
    if precision not in PRECISIONS:
        raise ValueError(f'precision={precision!r} not one of {", ".join(PRECISIONS)}')
    g = population_array(genes)
    ac = aircraft or Aircraft()
    params = model_params(ac)
    n = g.shape[0]
    active = np.array([in_box(row) for row in g], dtype=np.bool_)
    n_steps = np.zeros(n, dtype=np.int64)
    k_ws = np.zeros(n, dtype=np.int64)
    for i in range(n):
        if active[i]:
            n_steps[i], k_ws[i] = window_steps(protocol, float(g[i, 1]))
    g_safe = np.where(active[:, None], g, 0.5 * (np.ones((n, 1)) @ np.ones((1, 8))))
    g_safe[:, 1] = np.where(active, g_safe[:, 1], 1.0)
    theta0 = initial_alpha_rad(ac, float(protocol.initial_speed_mps))
    guards = np.array([protocol.max_pitch_rad, protocol.min_airspeed_mps,
                       protocol.max_airspeed_mps])
    raw = np.zeros((n, RAW_SIZE))
    rows = (int(n_steps.max(initial=0)) // record_every + 1) if record_every > 0 else 0
    traj = np.zeros((n, rows, N_TRAJ))
    arrays = model_arrays(params)
    previous = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(max(1, min(int(threads), _max_threads())))
    try:
        order = np.flatnonzero(active).astype(np.int64)
        if record_every > 0 or kernel == 'scalar' or order.size == 0:
            fly_batch_scalar(  # type: ignore[call-arg]
                g_safe, theta0, float(protocol.initial_speed_mps), n_steps, k_ws, protocol.dt_s,
                guards, *arrays, active, raw, traj, int(record_every))
        else:
            it = float(arrays[0][C_IT])
            fly_lanes(  # type: ignore[call-arg]
                order, _workers(order.size, numba.get_num_threads()), g_safe, theta0,
                float(protocol.initial_speed_mps), n_steps, k_ws, protocol.dt_s, guards, *arrays,
                raw, math.cos(it), math.sin(it), precision == 'mixed')
    finally:
        numba.set_num_threads(previous)
    return raw, active, traj


def evaluate_batch(genes: np.ndarray, protocol: EvaluationProtocol = DEFAULT_PROTOCOL,
                   aircraft: Aircraft | None = None, threads: int | None = None,
                   kernel: str = 'lanes', precision: str | None = None
                   ) -> list[EvaluationResult]:
    """Evaluate a population ``genes`` (N, 8), SI, ``GENE_NAMES`` order, in parallel.

    Never raises for a bad gait and never returns NaN: gene vectors outside the design box (or
    non-finite) are not simulated and come back ``invalid`` with a reason; diverging flights come
    back ``invalid`` with the guard that stopped them. ``threads`` = None uses numba's default
    (``NUMBA_NUM_THREADS``). ``wall_time_s`` of each result is the batch wall time / N.
    ``kernel`` = 'scalar' runs the one-individual-per-thread float64 kernel; ``precision``
    selects the lane kernel's arithmetic (``PRECISIONS``). ``genes`` must be (N, 8) or (8,).
    """
    g = population_array(genes)
    start = time.perf_counter()
    raw, active, _ = fly_batch(g, protocol, aircraft, threads, kernel=kernel,
                               precision=precision)
    wall = (time.perf_counter() - start) / max(1, g.shape[0])
    return [result_from_raw(raw[i], protocol, wall) if active[i]
            else outside_box_result(g[i], protocol) for i in range(g.shape[0])]


def default_threads() -> int:
    """Threads numba uses by default (``NUMBA_NUM_THREADS`` or the core count)."""
    return int(os.environ.get('NUMBA_NUM_THREADS', _max_threads()))


def _max_threads() -> int:
    return int(getattr(numba.config, 'NUMBA_NUM_THREADS'))  # noqa: B009
