"""Write the gait set of the time-step convergence study (``flap_sim.core.convergence``).

Usage: .venv/bin/python src/flap_sim/benchmarks/make_convergence_gaits.py RUN_DIR... \\
       [--out src/flap_sim/test/data/dt_convergence_gaits.csv] [--seed 12]

Rows: every gait of the ``front.csv`` of each run directory given (kind ``front``), one small
perturbation of each (``near_front``: every gene moved by up to 2 % of its design range,
clipped to the box) and as many uniform random gaits of the design box (``random``, at least
120). The shipped file was written from a demo-spec search at dt 5 ms (both experiments, 150
generations); docs/benchmarks.md says which.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, GENE_NAMES

DEFAULT_OUT = Path(__file__).resolve().parents[1] / 'test' / 'data' / 'dt_convergence_gaits.csv'


def read_front(path: Path) -> np.ndarray:
    """The genes of a ``front.csv`` (GENE_NAMES columns)."""
    with open(path, newline='', encoding='utf-8') as handle:
        return np.array([[float(r[n]) for n in GENE_NAMES] for r in csv.DictReader(handle)])


def main() -> None:
    """Build the set and write it."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('runs', nargs='+', type=Path, help='run directories holding front.csv')
    p.add_argument('--out', type=Path, default=DEFAULT_OUT)
    p.add_argument('--seed', type=int, default=12)
    args = p.parse_args()
    rng = np.random.default_rng(args.seed)
    front = np.vstack([read_front(run / 'front.csv') for run in args.runs])
    width = DESIGN_UPPER - DESIGN_LOWER
    near = np.clip(front + rng.uniform(-0.02, 0.02, front.shape) * width, DESIGN_LOWER,
                   DESIGN_UPPER)
    n_random = max(120, front.shape[0])
    random = DESIGN_LOWER + rng.random((n_random, 8)) * width
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, 'w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(['kind', *GENE_NAMES])
        for kind, block in (('front', front), ('near_front', near), ('random', random)):
            writer.writerows([kind, *(repr(float(v)) for v in row)] for row in block)
    print(f'{args.out}: {front.shape[0]} front, {near.shape[0]} near_front, {n_random} random')


if __name__ == '__main__':
    main()
