"""The analysis figures: merged front (Fig. 1), parameters vs speed (Fig. 2), baseline check,
model calibration.

Matplotlib is driven through its object API on the non-interactive Agg canvas, so figures are
written headless and nothing global (pyplot state, the backend) is touched.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from flap_controller.core.gait_model import GaitModel
from flap_optimizer.innovization.front import MergedFront
from flap_optimizer.innovization.models import ParameterFits
from flap_optimizer.innovization.paper import (
    PAPER_MIN_POWER_SPEED_MPS,
    PAPER_MIN_POWER_W,
    display_unit,
    symbol,
    to_display,
)
from flap_sim.core.kinematics import GENE_NAMES
from flap_sim.core.protocol import STATUS_INVALID

_MARKERS = {'max_speed': 'o', 'min_speed': 's'}


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path


def plot_front(front: MergedFront, path: str | Path) -> Path:
    """Write Fig. 1: merged Pareto points coloured by run, marker by experiment."""
    fig = Figure(figsize=(7.0, 4.8), layout='constrained')
    ax = fig.add_subplot()
    colours = _run_colours(len(front.runs))
    for i, run in enumerate(front.runs):
        on = front.run_index == i
        if run.n_points:
            ax.scatter(run.speed_mps, run.power_w, s=8, marker=_MARKERS[run.experiment],
                       facecolors='none', edgecolors=colours[i], alpha=0.25, linewidths=0.6)
        ax.scatter(front.speed_mps[on], front.power_w[on], s=16, marker=_MARKERS[run.experiment],
                   color=colours[i], label=f'{run.label} ({int(np.sum(on))} pts)')
    ax.plot(front.speed_mps, front.power_w, color='0.3', lw=0.8, zorder=0,
            label='merged envelope')
    k = front.argmin_power
    ax.scatter([front.speed_mps[k]], [front.power_w[k]], marker='*', s=160, color='gold',
               edgecolors='k', zorder=5,
               label=f'our min {front.power_w[k]:.1f} W @ {front.speed_mps[k]:.1f} m/s')
    ax.scatter([PAPER_MIN_POWER_SPEED_MPS], [PAPER_MIN_POWER_W], marker='X', s=110,
               color='crimson', edgecolors='k', zorder=5,
               label=f'paper min {PAPER_MIN_POWER_W:.0f} W @ {PAPER_MIN_POWER_SPEED_MPS} m/s')
    for lo, hi in front.gaps:
        ax.axvspan(lo, hi, color='orange', alpha=0.12, lw=0)
    ax.set_xlabel('speed [m/s]')
    ax.set_ylabel('power [W]')
    ax.set_title("Merged Pareto front (faint: each run's own front)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='best')
    return _save(fig, Path(path))


def plot_parameters(front: MergedFront, fits: dict[str, ParameterFits],
                    path: str | Path) -> Path:
    """Write Fig. 2: each gene against speed, with the automatic fit, its band, the paper fit."""
    fig = Figure(figsize=(12.0, 9.0), layout='constrained')
    axes = fig.subplots(4, 2).ravel()
    v = front.speed_mps
    grid = np.linspace(float(np.min(v)), float(np.max(v)), 300)
    colours = _run_colours(len(front.runs))
    for ax, (i, name) in zip(axes, enumerate(GENE_NAMES), strict=True):
        f = fits[name]
        ax.scatter(v, to_display(name, front.genes[:, i]), s=7,
                   c=[colours[j] for j in front.run_index], alpha=0.7)
        lower, upper = f.auto.band(grid)
        ax.fill_between(grid, to_display(name, lower), to_display(name, upper),
                        color='C0', alpha=0.2, lw=0, label='95% band')
        ax.plot(grid, to_display(name, f.auto(grid)), color='C0', lw=1.6,
                label=f'auto deg {f.auto.degree}: R2 {f.auto.r2:.2f}')
        ax.plot(grid, to_display(name, f.paper(grid)), color='C3', lw=1.0, ls='--',
                label=f'paper deg {f.paper.degree}: R2 {f.paper.r2:.2f}')
        unit = display_unit(name)
        unit_text = 'fraction of period' if unit == '1' else unit
        ax.set_ylabel(f'{symbol(name)} [{unit_text}]')
        ax.set_title(f'{symbol(name)} (degree {f.auto.degree}; paper {f.paper.degree})',
                     fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc='best')
    for ax in axes[-2:]:
        ax.set_xlabel('speed [m/s]')
    return _save(fig, Path(path))


def plot_baseline(rows: Sequence[dict], path: str | Path,
                  front_speed_mps: np.ndarray | None = None,
                  front_power_w: np.ndarray | None = None) -> Path:
    """Write the baseline check: single-objective optimum per target against the front."""
    fig = Figure(figsize=(7.0, 4.8), layout='constrained')
    ax = fig.add_subplot()
    if front_speed_mps is not None and front_power_w is not None:
        order = np.argsort(front_speed_mps)
        ax.plot(np.asarray(front_speed_mps)[order], np.asarray(front_power_w)[order], '.-',
                color='0.5', ms=4, lw=0.8, label='merged NSGA-II front')
    for row in rows:
        if not row.get('found'):
            ax.axvline(row['target_mps'], color='0.7', ls=':', lw=0.8)
            continue
        dominated = row.get('verdict') == 'dominated'
        ax.scatter([row['speed_mps']], [row['power_w']], marker='v' if dominated else '^',
                   s=60, color='crimson' if dominated else 'seagreen', edgecolors='k', zorder=4)
        ax.annotate(f"{row['target_mps']:g}", (row['speed_mps'], row['power_w']),
                    textcoords='offset points', xytext=(4, 4), fontsize=7)
    ax.scatter([], [], marker='v', color='crimson', edgecolors='k',
               label='baseline, dominated by front')
    ax.scatter([], [], marker='^', color='seagreen', edgecolors='k',
               label='baseline, not dominated')
    ax.set_xlabel('speed [m/s]')
    ax.set_ylabel('power [W]')
    ax.set_title('Single-objective baseline at fixed target speeds (dotted: none feasible)')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, Path(path))


def _run_colours(n: int) -> list[tuple[float, float, float, float]]:
    from matplotlib import colormaps

    cmap = colormaps['tab10' if n <= 10 else 'tab20']
    return [cmap(i % cmap.N) for i in range(max(n, 1))]


def plot_calibration(rows: Sequence[dict[str, Any]], model: GaitModel,
                     path: str | Path) -> Path:
    """Flown speed against the model's argument, and the inverse the calibrated model uses."""
    fig = Figure(figsize=(6.4, 4.6), layout='constrained')
    ax = fig.add_subplot()
    a = np.array([r['argument_mps'] for r in rows])
    v = np.array([r['speed_mps'] for r in rows])
    level = np.array([r['status'] == 'ok' for r in rows])
    invalid = np.array([r['status'] == STATUS_INVALID for r in rows])
    ax.plot(a, a, color='0.6', linestyle='--', linewidth=1.0, label='flown = argument')
    lo, hi = model.speed_domain_mps
    wanted = np.linspace(lo, hi, 400)
    chosen = np.array([model.argument(w) for w in wanted])
    ax.plot(chosen, wanted, '.', color='tab:blue', markersize=2.5,
            label='used for a desired speed (inverse)')
    ax.scatter(a[level], v[level], s=18, color='tab:green', zorder=3, label='level (band ≤ 1 m)')
    ax.scatter(a[~level & ~invalid], v[~level & ~invalid], s=18, color='tab:orange', zorder=3,
               label='not level')
    ax.scatter(a[invalid], v[invalid], s=18, marker='x', color='tab:red', zorder=3,
               label='invalid (guard)')
    ax.set_xlabel('model speed argument [m/s]')
    ax.set_ylabel('mean speed flown [m/s]')
    ax.set_title('Gait model calibration (evaluation protocol)')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, Path(path))
