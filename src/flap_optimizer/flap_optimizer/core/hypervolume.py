"""Hypervolume of a 2-objective (speed, power) front against a fixed reference point."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from flap_optimizer.core.config import HypervolumeConfig


def hypervolume_2d(f: np.ndarray, ref: tuple[float, float]) -> float:
    """Exact area dominated by the rows of ``f`` (N, 2, minimization) and bounded by ``ref``."""
    if f.size == 0:
        return 0.0
    pts = f[(f[:, 0] < ref[0]) & (f[:, 1] < ref[1])]
    if pts.size == 0:
        return 0.0
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]
    area = 0.0
    best_f1 = ref[1]
    for f0, f1 in pts:
        if f1 < best_f1:
            area += (ref[0] - f0) * (best_f1 - f1)
            best_f1 = f1
    return float(area)


def normalized_hypervolume(experiment: str, speed_mps: np.ndarray, power_w: np.ndarray,
                           config: HypervolumeConfig) -> float:
    """Normalized HV in [0, 1] of feasible points (speed, power) for ``experiment``.

    ``max_speed``: reference (speed_min_mps, power_ref_w), objectives (-speed, power);
    ``min_speed``: reference (speed_max_mps, power_ref_w), objectives (speed, power).
    Speeds are clipped to [speed_min_mps, speed_max_mps]; the area is divided by
    (speed_max_mps - speed_min_mps) * power_ref_w.
    """
    speed = np.clip(np.asarray(speed_mps, dtype=np.float64), config.speed_min_mps,
                    config.speed_max_mps)
    power = np.asarray(power_w, dtype=np.float64)
    if experiment == 'max_speed':
        f = np.column_stack([-speed, power])
        ref = (-config.speed_min_mps, config.power_ref_w)
    else:
        f = np.column_stack([speed, power])
        ref = (config.speed_max_mps, config.power_ref_w)
    scale = (config.speed_max_mps - config.speed_min_mps) * config.power_ref_w
    return hypervolume_2d(f, ref) / scale


def write_history(path: Path, history: Sequence[tuple[int, int, float]]) -> None:
    """Write ``generation,evaluations,hypervolume`` rows to a CSV file."""
    lines = ['generation,evaluations,hypervolume']
    lines += [f'{g},{e},{hv:.10g}' for g, e, hv in history]
    path.write_text('\n'.join(lines) + '\n')


def plot_history(path: Path, history: Sequence[tuple[int, int, float]], title: str) -> None:
    """Plot hypervolume against generation to a PNG file."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    gens = [h[0] for h in history]
    ax.plot(gens, [h[2] for h in history], marker='.' if len(gens) < 60 else None)
    ax.set_xlabel('generation')
    ax.set_ylabel('normalized hypervolume')
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
