"""Batch-engine throughput, lane (SIMD) kernel vs the one-gait-per-thread scalar kernel.

Usage: .venv/bin/python src/flap_sim/benchmarks/bench_batch.py [--population 64] [--cores 2]
       [--duration 60] [--repeats 3] [--random]

All gaits fly the whole protocol unless ``--random`` (uniform in the design box: most trip a
guard early, which the lane kernel absorbs by refilling lanes). Prints min and median of the
repeats and the load average, since the machine may be shared.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from dataclasses import replace

import numpy as np

from flap_sim.commands import parse_gait
from flap_sim.core.batch import evaluate_batch
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER
from flap_sim.core.protocol import EvaluationProtocol


def main() -> None:
    """Run the comparison and print a table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--population', type=int, default=64)
    p.add_argument('--cores', type=int, default=os.cpu_count() or 1)
    p.add_argument('--duration', type=float, default=60.0)
    p.add_argument('--repeats', type=int, default=3)
    p.add_argument('--random', action='store_true', help='random gaits from the design box')
    args = p.parse_args()
    protocol = EvaluationProtocol(duration_s=args.duration,
                                  window_s=min(20.0, 0.5 * args.duration))
    rng = np.random.default_rng(0)
    if args.random:
        genes = DESIGN_LOWER + rng.random((args.population, 8)) * (DESIGN_UPPER - DESIGN_LOWER)
    else:
        genes = np.repeat(parse_gait([])[None, :], args.population, axis=0)
        genes[:, 1] = rng.uniform(0.5, 0.7, args.population)
    tiny = replace(protocol, duration_s=0.1, window_s=0.05)
    for kernel in ('lanes', 'scalar'):
        start = time.perf_counter()
        evaluate_batch(genes[:16], tiny, threads=1, kernel=kernel)
        print(f'{kernel}: compile or cache load {time.perf_counter() - start:.2f} s')
    print(f'nproc {os.cpu_count()}, load average before {os.getloadavg()}')
    print(f'{"kernel":8s} {"sim-s/s/core min":>17s} {"median":>8s} {"evals/s/core":>13s}'
          f' (evaluations of {args.duration:g} s)')
    rates = {}
    for kernel in ('lanes', 'scalar'):
        walls = []
        sim_s = 0.0
        for _ in range(args.repeats):
            start = time.perf_counter()
            res = evaluate_batch(genes, protocol, threads=args.cores, kernel=kernel)
            walls.append(time.perf_counter() - start)
            sim_s = sum(r.sim_time_s for r in res)
        best = sim_s / min(walls) / args.cores
        med = sim_s / statistics.median(walls) / args.cores
        rates[kernel] = best
        evals = args.population / min(walls) / args.cores
        print(f'{kernel:8s} {best:17.0f} {med:8.0f} {evals:13.2f}')
    print(f'lanes / scalar: {rates["lanes"] / rates["scalar"]:.2f}x; '
          f'load average after {os.getloadavg()}')


if __name__ == '__main__':
    main()
