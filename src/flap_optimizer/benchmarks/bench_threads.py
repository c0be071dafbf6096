"""How the batch engine scales with threads on the optimizer's own batches; prints the figures.

    .venv/bin/python src/flap_optimizer/benchmarks/bench_threads.py [--n 48,96,192,288,512]
        [--threads 2] [--pairs 21] [--duration 60]

For each batch size: the demo's seeded population (``seeding.seeded_population(n, 3)``: about
half of it flies the whole protocol, the rest trips a guard early), evaluated on one thread and
right after on ``--threads`` threads, ``--pairs`` times. A batch of 96 takes a tenth of a
second here and these hosts are noisy, so the figure is the median of the ratios of adjacent
pairs (with its quartiles), not a ratio of two medians taken apart.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from flap_optimizer.core.seeding import seeded_population
from flap_sim.commands import cpu_description
from flap_sim.core.batch import evaluate_batch
from flap_sim.core.protocol import EvaluationProtocol


def paired(genes: np.ndarray, protocol: EvaluationProtocol, threads: int, pairs: int
           ) -> tuple[list[float], list[float]]:
    """Wall times of ``pairs`` adjacent (one thread, ``threads`` threads) evaluations."""
    one, many = [], []
    for _ in range(pairs):
        start = time.perf_counter()
        evaluate_batch(genes, protocol, threads=1)
        one.append(time.perf_counter() - start)
        start = time.perf_counter()
        evaluate_batch(genes, protocol, threads=threads)
        many.append(time.perf_counter() - start)
    return one, many


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--n', default='48,96,192,288,512', help='batch sizes, comma-separated')
    parser.add_argument('--threads', type=int, default=2)
    parser.add_argument('--pairs', type=int, default=21)
    parser.add_argument('--duration', type=float, default=60.0, help='flight duration [s]')
    args = parser.parse_args()
    protocol = EvaluationProtocol(duration_s=args.duration, window_s=min(20.0, args.duration / 3))
    cpu = cpu_description()
    print(f'CPU: {cpu["cpu_model"]} ({cpu["logical_cpus"]} logical CPUs; '
          f'{" ".join(str(v) for v in cpu["vector_extensions"])})')  # type: ignore[union-attr]
    evaluate_batch(seeded_population(16, 3), protocol, threads=args.threads)  # compile or load
    many = f'{args.threads} threads /s'
    print(f'{"gaits":>5s} {"whole flights":>13s} {"1 thread /s":>12s} {many:>13s} '
          f'{"ratio (median of pairs)":>24s} {"quartiles":>11s}')
    for n in (int(x) for x in args.n.split(',')):
        genes = seeded_population(n, 3)
        whole = sum(r.sim_time_s == protocol.duration_s
                    for r in evaluate_batch(genes, protocol, threads=args.threads))
        one, many = paired(genes, protocol, args.threads, args.pairs)
        ratio = np.array(one) / np.array(many)
        q1, q3 = np.percentile(ratio, [25, 75])
        print(f'{n:5d} {whole:13d} {n / np.median(one):12.1f} {n / np.median(many):13.1f} '
              f'{np.median(ratio):23.2f}x {q1:5.2f}-{q3:.2f}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
