"""Latin-hypercube probe of a slow-flight box: writes the level gaits slower than 10 m/s.

This is how ``docs/slow_flight_seed.csv`` was found (one level gait, 9.22 m/s, 454 W, out of
4000; about 1 min on 2 cores). The box is narrower than the design box where it matters for
slow flight: large dihedral amplitude, short periods, positive twist offsets (more incidence).

    .venv/bin/python scripts/slow_seed_probe.py --out docs/slow_flight_seed.csv
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from scipy.stats import qmc

from flap_optimizer.core.archive import write_front
from flap_sim.core.batch import evaluate_batch
from flap_sim.core.protocol import EvaluationProtocol

D = math.radians
#: (lower, upper) per gene, GENE_NAMES order.
BOX = np.array([(D(15), D(45)), (0.2, 0.45), (D(-3), D(12)), (0.0, D(45)), (0.0, 1.0),
                (D(-6), D(10)), (0.0, D(45)), (0.0, 1.0)])


def main() -> int:
    """Sample, evaluate under the evaluation protocol, keep the level ones below --below."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, required=True, help='front.csv to write')
    parser.add_argument('--samples', type=int, default=4000)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--below', type=float, default=10.0, help='speeds kept, m/s')
    args = parser.parse_args()
    genes = qmc.scale(qmc.LatinHypercube(d=8, seed=args.seed).random(args.samples),
                      BOX[:, 0], BOX[:, 1])
    results = evaluate_batch(genes, EvaluationProtocol())
    keep = [i for i, r in enumerate(results) if r.feasible and r.speed_mps < args.below]
    flew = sum(1 for r in results if r.status != 'invalid')
    print(f'{args.samples} gaits: {flew} flew the whole flight, {len(keep)} level below '
          f'{args.below:g} m/s')
    for i in keep:
        print(f'  {results[i].speed_mps:.3f} m/s, {results[i].power_w:.1f} W')
    write_front(args.out, genes[keep], np.array([results[i].speed_mps for i in keep]),
                np.array([results[i].power_w for i in keep]))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
