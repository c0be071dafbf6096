"""Benchmark the evaluation backends and the optimizer's memory; prints the figures.

    .venv/bin/python src/flap_optimizer/benchmarks/bench_backends.py [--n 96] [--duration 60]

Each throughput is the median of ``--repeats`` batches after a warm-up batch on the same
protocol (the first long batch of a fresh process pays one-off allocations).

1. local throughput: evaluate_batch in-process, threads = cores;
2. ros throughput with 1 and with N (= cores) managed sim instances, the same batch
   (targets: ros(N) / local >= 0.9, ros(2) / ros(1) >= 1.8 on 2 free cores);
3. peak RSS of an optimizer process at paper population (500) for a few generations of a
   short protocol (target < 1 GiB): the archive is appended to disk, never held, so memory
   does not grow with generations.
"""

from __future__ import annotations

import argparse
import importlib.util
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from flap_optimizer.core.backend import LocalBackend, cpu_count
from flap_optimizer.core.seeding import seeded_population
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER
from flap_sim.core.protocol import EvaluationProtocol

RSS_SCRIPT = """
import resource, sys, tempfile
from pathlib import Path
from flap_optimizer.core.backend import LocalBackend
from flap_optimizer.core.config import config_from_mapping
from flap_optimizer.core.experiment import run_all
from flap_optimizer.bag import write_generation_bag
cfg = config_from_mapping({'algorithm': {'population': 500, 'generations': int(sys.argv[1])},
                           'protocol': {'duration_s': 2.0, 'window_s': 0.5},
                           'runs': {'experiments': ['max_speed'], 'runs': 1},
                           'evaluation': {'backend': 'local'}})
with tempfile.TemporaryDirectory() as d:
    run_all(cfg, Path(d), LocalBackend(), bag_writer=write_generation_bag)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def _genes(n: int) -> np.ndarray:
    x = seeded_population(n, 3)
    return np.clip(x, DESIGN_LOWER, DESIGN_UPPER)


def _median_rate(evaluate, genes: np.ndarray, protocol: EvaluationProtocol,
                 repeats: int) -> float:
    """Median evaluations/s over ``repeats`` batches, after one warm-up on the same protocol."""
    evaluate(genes[:8], protocol)  # compile / first-touch allocations at this flight length
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        evaluate(genes, protocol)
        rates.append(len(genes) / (time.perf_counter() - t))
    return float(np.median(rates))


def bench_local(genes: np.ndarray, protocol: EvaluationProtocol, repeats: int,
                threads: int = 0) -> float:
    return _median_rate(LocalBackend(threads=threads).evaluate, genes, protocol, repeats)


def bench_ros(genes: np.ndarray, protocol: EvaluationProtocol, instances: int,
              repeats: int) -> float:
    import rclpy

    from flap_optimizer.ros_backend import RosBackend
    from flap_optimizer.ros_environment import prepare_ros_environment
    from flap_optimizer.ros_session import Session

    prepare_ros_environment()
    rclpy.init()
    node = rclpy.create_node('bench_optimizer')
    session = Session(node)
    backend = None
    try:
        with tempfile.TemporaryDirectory() as d:
            backend = RosBackend(node, session.executor, instances=instances, log_dir=Path(d))
            return _median_rate(backend.evaluate, genes, protocol, repeats)
    finally:
        if backend is not None:
            backend.close()
        session.close()
        node.destroy_node()
        rclpy.try_shutdown()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--n', type=int, default=96, help='gaits per batch')
    parser.add_argument('--duration', type=float, default=60.0, help='flight duration [s]')
    parser.add_argument('--repeats', type=int, default=3, help='batches per backend (median)')
    parser.add_argument('--rss-generations', type=int, default=3)
    parser.add_argument('--skip-ros', action='store_true')
    args = parser.parse_args()
    protocol = EvaluationProtocol(duration_s=args.duration, window_s=min(20.0, args.duration / 3))
    genes = _genes(args.n)
    cores = cpu_count()
    print(f'cores: {cores}; batch: {args.n} gaits x {args.duration:g} s flights; median of '
          f'{args.repeats} batches after a warm-up batch')
    local = bench_local(genes, protocol, args.repeats)
    local_one = bench_local(genes, protocol, args.repeats, threads=1)
    print(f'local backend ({cores} threads): {local:.1f} evals/s; 1 thread: {local_one:.1f} '
          f'(the engine itself scales {local / local_one:.2f}x on this batch)')
    if args.skip_ros or importlib.util.find_spec('flap_sim.sim_node') is None:
        print('ros backend: skipped (flap_sim.sim_node not available)' if not args.skip_ros
              else 'ros backend: skipped')
    else:
        one = bench_ros(genes, protocol, 1, args.repeats)
        many = bench_ros(genes, protocol, cores, args.repeats)
        print(f'ros backend, 1 instance: {one:.1f} evals/s')
        print(f'ros backend, {cores} instances: {many:.1f} evals/s')
        print(f'ros({cores}) / local = {many / local:.3f} (target >= 0.9)')
        print(f'ros({cores}) / ros(1) = {many / one:.3f} (target >= 1.8 with 2 free cores)')
        print(f'ros(1) / local(1 thread) = {one / local_one:.3f} (one instance vs in-process)')
    rss = subprocess.run([sys.executable, '-c', RSS_SCRIPT, str(args.rss_generations)],
                         capture_output=True, text=True, check=True)
    kib = int(rss.stdout.strip().splitlines()[-1])
    print(f'peak RSS, population 500 x {args.rss_generations} generations (local backend): '
          f'{kib / 1024:.0f} MiB (target < 1024 MiB)')
    print(f'this process peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f}'
          ' MiB')
    return 0


if __name__ == '__main__':
    sys.exit(main())
