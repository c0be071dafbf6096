"""The time-step convergence study: each step against a step four times finer, on one gait set.

Usage: .venv/bin/python src/flap_sim/benchmarks/bench_time_step.py [--dt 2.5e-3,5e-3,7.5e-3,1e-2]
       [--precision mixed,float64] [--json]

For each step and precision: statuses identical (and flips of gaits whose band is within 5 cm
of the limit), flights that complete, the largest difference of mean speed and of power, the
verdict of ``flap_sim.core.convergence``, and the wall time of the coarse batch. The gait set
is ``src/flap_sim/test/data/dt_convergence_gaits.csv``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from dataclasses import asdict, replace

from flap_sim.core.batch import evaluate_batch
from flap_sim.core.convergence import compare, load_gaits
from flap_sim.core.protocol import EvaluationProtocol


def main() -> None:
    """Run the study and print one row per (step, precision)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--dt', default='2.5e-3,5e-3,7.5e-3,1e-2')
    p.add_argument('--precision', default='mixed,float64')
    p.add_argument('--json', action='store_true')
    args = p.parse_args()
    genes, _ = load_gaits()
    base = EvaluationProtocol()
    rows = []
    for dt in (float(v) for v in args.dt.split(',')):
        for precision in args.precision.split(','):
            coarse_p = replace(base, dt_s=dt)
            start = time.perf_counter()
            coarse = evaluate_batch(genes, coarse_p, precision=precision)
            wall = time.perf_counter() - start
            fine = evaluate_batch(genes, replace(base, dt_s=dt / 4), precision='float64')
            c = compare(coarse, fine, coarse_p, dt)
            rows.append({**asdict(c), 'precision': precision, 'passes': c.passes,
                         'coarse_wall_s': wall})
    if args.json:
        print(json.dumps({'cpu': platform.processor() or platform.machine(),
                          'cores': os.cpu_count(), 'gaits': int(genes.shape[0]),
                          'rows': rows}, indent=2))
        return
    print(f'{genes.shape[0]} gaits, 60 s protocol, each step against step/4 (float64)')
    print('dt [ms] | precision | status identical | flips near band | flips elsewhere | '
          'completed | max |dv| [m/s] | max |dP|/P | passes | wall [s]')
    for r in rows:
        print(f'{r["dt_s"] * 1e3:g} | {r["precision"]} | {r["status_identical"]}/{r["gaits"]} | '
              f'{r["status_flips_near_band"]} | {r["status_flips_elsewhere"]} | '
              f'{r["completed"]} | {r["max_speed_diff_mps"]:.4f} | '
              f'{100 * r["max_power_diff_rel"]:.3f} % | {r["passes"]} | '
              f'{r["coarse_wall_s"]:.1f}')


if __name__ == '__main__':
    main()
