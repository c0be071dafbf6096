"""The ``flap evaluate`` and ``flap bench`` subcommands of flap_sim."""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import time
from dataclasses import asdict, replace

import numpy as np

from flap_sim.core.aircraft import load_aircraft
from flap_sim.core.batch import DEFAULT_PRECISION, default_threads, evaluate_batch, fly_batch
from flap_sim.core.evaluation import result_from_raw
from flap_sim.core.kinematics import (
    CLI_NAMES,
    DESIGN_LOWER,
    DESIGN_UPPER,
    GENE_IS_ANGLE,
    check_genes_in_box,
)
from flap_sim.core.lanes import LANES
from flap_sim.core.protocol import EvaluationProtocol
from flap_sim.core.reference import TRAJECTORY_COLUMNS, evaluate_reference
from flap_sim.core.units import deg_to_rad, rad_to_deg

#: Spacing of the rows of ``flap evaluate --trajectory`` [s].
TRAJECTORY_PERIOD_S = 0.01

#: Default gait (CLI units): flies level near 11 m/s with the default aircraft and protocol.
DEFAULT_GAIT: dict[str, float] = {
    'a_di_deg': 27.605, 'p_di_s': 0.4233, 'r_twi_deg': 2.239, 'a_twi_deg': 1.427,
    'phase_twi': 0.3954, 'r_twe_deg': -2.778, 'a_twe_deg': 12.965, 'phase_twe': 0.3369,
}


def parse_gait(assignments: list[str]) -> np.ndarray:
    """Turn ``name=value`` strings (``CLI_NAMES``) into 8 SI genes; missing names: defaults."""
    values = dict(DEFAULT_GAIT)
    for item in assignments:
        name, sep, text = item.partition('=')
        if not sep or name not in CLI_NAMES:
            raise ValueError(f'unknown gait parameter {item!r}; expected one of '
                             f'{", ".join(CLI_NAMES)} as name=value')
        try:
            values[name] = float(text)
        except ValueError:
            raise ValueError(f'{name}: not a number: {text!r}') from None
    genes = np.array([deg_to_rad(values[n]) if a else values[n]
                      for n, a in zip(CLI_NAMES, GENE_IS_ANGLE, strict=True)])
    for i, name in enumerate(CLI_NAMES):
        lo, hi = DESIGN_LOWER[i], DESIGN_UPPER[i]
        if GENE_IS_ANGLE[i]:
            lo, hi = rad_to_deg(lo), rad_to_deg(hi)
        if not math.isfinite(values[name]) or not lo - 1e-9 <= values[name] <= hi + 1e-9:
            raise ValueError(f'{name}={values[name]!r} outside the allowed range '
                             f'[{lo:g}, {hi:g}]')
    check_genes_in_box(genes)
    return genes


def _evaluate(args: argparse.Namespace) -> int:
    genes = parse_gait(args.gait)
    aircraft = load_aircraft(args.aircraft)
    protocol = EvaluationProtocol()
    if args.reference:
        result = evaluate_reference(genes, protocol, aircraft)
        traj = None
    else:
        every = max(1, round(TRAJECTORY_PERIOD_S / protocol.dt_s)) if args.trajectory else 0
        start = time.perf_counter()
        raw, _, traj = fly_batch(genes[None, :], protocol, aircraft, record_every=every)
        result = result_from_raw(raw[0], protocol, time.perf_counter() - start)
    if args.trajectory:
        if traj is None:
            raise ValueError('--trajectory is not available with --reference')
        rows = traj[0][: int(round(result.sim_time_s / protocol.dt_s)) // every + 1]
        with open(args.trajectory, 'w', newline='', encoding='utf-8') as handle:
            writer = csv.writer(handle)
            writer.writerow(TRAJECTORY_COLUMNS)
            writer.writerows(rows.tolist())
    out = asdict(result)
    shown = [rad_to_deg(g) if a else float(g) for g, a in zip(genes, GENE_IS_ANGLE, strict=True)]
    out['genes'] = dict(zip(CLI_NAMES, shown, strict=True))
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for key, value in out.items():
            print(f'{key}: {value}')
    return 0


def register_evaluate(subparsers: argparse._SubParsersAction) -> None:
    """Add ``flap evaluate``."""
    p = subparsers.add_parser(
        'evaluate', help='evaluate one gait with the default protocol',
        description='Evaluate one gait (60 s flight, last 20 s measured). Gait parameters as '
        'name=value: ' + ', '.join(f'{k} (default {v:g})' for k, v in DEFAULT_GAIT.items()))
    p.add_argument('gait', nargs='*', help='name=value (angles in degrees)')
    p.add_argument('--json', action='store_true', help='print JSON')
    p.add_argument('--trajectory', metavar='FILE.csv', help='write a time series (every 10 ms)')
    p.add_argument('--aircraft', metavar='FILE.yaml', help='aircraft parameters')
    p.add_argument('--reference', action='store_true', help='use the (slow) scalar reference')
    p.set_defaults(func=_evaluate)


def _timed(genes: np.ndarray, protocol: EvaluationProtocol, cores: int, kernel: str,
           precision: str | None) -> tuple[float, float]:
    """(wall s, simulated s) of one evaluation of ``genes``."""
    start = time.perf_counter()
    results = evaluate_batch(genes, protocol, threads=cores, kernel=kernel, precision=precision)
    return time.perf_counter() - start, sum(r.sim_time_s for r in results)


def _interleaved(genes: np.ndarray, default: EvaluationProtocol, previous: EvaluationProtocol,
                 cores: int, repeats: int) -> tuple[list[float], list[float], float, float]:
    """Wall times of the default and the previous configuration, timed in turn (default,
    previous, default, ...) so that a slow spell of a shared host weighs on both alike; and
    the simulated seconds of each."""
    walls: list[float] = []
    prev_walls: list[float] = []
    sim_s = prev_sim_s = 0.0
    for _ in range(repeats):
        wall, sim_s = _timed(genes, default, cores, 'lanes', None)
        walls.append(wall)
        wall, prev_sim_s = _timed(genes, previous, cores, 'lanes', PREVIOUS_PRECISION)
        prev_walls.append(wall)
    return walls, prev_walls, sim_s, prev_sim_s


#: The configuration before the convergence study (issue 12): 1 ms steps, all float64.
PREVIOUS_DT_S = 1e-3
PREVIOUS_PRECISION = 'float64'
#: The paper's protocol: 3 runs x 2 experiments x population 500 x 1000 generations.
PAPER_EVALUATIONS = 3 * 2 * 500 * 1000


def cpu_description() -> dict[str, object]:
    """The CPU model and its SIMD extensions (from /proc/cpuinfo where there is one)."""
    model, flags = platform.processor() or platform.machine(), set()
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as handle:
            for line in handle:
                key, _, value = line.partition(':')
                if key.strip() == 'model name':
                    model = value.strip()
                elif key.strip() == 'flags':
                    flags = set(value.split())
                    break
    except OSError:
        pass
    vector = sorted(f for f in flags if f.startswith(('avx', 'sse4', 'fma')))
    return {'cpu_model': model, 'vector_extensions': vector,
            'logical_cpus': os.cpu_count()}


def _bench(args: argparse.Namespace) -> int:
    cores = int(args.cores) if args.cores else default_threads()
    if cores < 1:
        raise ValueError(f'cores={cores} outside the allowed range [1, {default_threads()}]')
    if args.population < 1:
        raise ValueError(f'population={args.population} outside the allowed range [1, 100000]')
    if not 1 <= args.repeats <= 1000:
        raise ValueError(f'repeats={args.repeats} outside the allowed range [1, 1000]')
    protocol = EvaluationProtocol()
    previous = replace(protocol, dt_s=PREVIOUS_DT_S)
    rng = np.random.default_rng(0)
    base = np.array([parse_gait([])])
    genes = np.repeat(base, args.population, axis=0)
    genes[:, 1] = rng.uniform(0.5, 0.7, args.population)  # all fly the whole 60 s
    start = time.perf_counter()
    tiny = replace(protocol, duration_s=0.1, window_s=0.05)
    evaluate_batch(np.repeat(genes[:1], LANES, axis=0), tiny, threads=1)
    evaluate_batch(np.repeat(genes[:1], LANES, axis=0), tiny, threads=1,
                   precision=PREVIOUS_PRECISION)
    evaluate_batch(genes[:1], tiny, threads=1, kernel='scalar')
    compile_s = time.perf_counter() - start
    walls, prev_walls, sim_s, prev_sim_s = _interleaved(genes, protocol, previous, cores,
                                                        args.repeats)
    batch_s, prev_s = min(walls), min(prev_walls)
    pair_ratios = [p / w for w, p in zip(walls, prev_walls, strict=True)]
    n_scalar = min(args.population, cores)
    scalar_s, scalar_sim_s = _timed(genes[:n_scalar], protocol, cores, 'scalar', None)
    short = replace(protocol, duration_s=args.reference_seconds,
                    window_s=min(protocol.window_s, 0.5 * args.reference_seconds))
    start = time.perf_counter()
    ref = evaluate_reference(genes[0], short)
    ref_s = time.perf_counter() - start
    batch_rate = sim_s / batch_s / cores
    prev_rate = prev_sim_s / prev_s / cores
    scalar_rate = scalar_sim_s / scalar_s / min(cores, n_scalar)
    ref_rate = ref.sim_time_s / ref_s
    machine_cores = os.cpu_count() or cores
    paper_sim_s = PAPER_EVALUATIONS * protocol.duration_s
    out = {
        **cpu_description(),
        'cores': cores,
        'population': args.population,
        'lanes_per_worker': LANES,
        'jit_compile_or_cache_load_s': compile_s,
        'dt_s': protocol.dt_s,
        'precision': DEFAULT_PRECISION,
        'batch_wall_s': batch_s,
        'batch_wall_s_all_repeats': walls,
        'batch_evals_per_s_per_core': args.population / batch_s / cores,
        'batch_sim_seconds_per_s_per_core': batch_rate,
        'previous_configuration': {'dt_s': PREVIOUS_DT_S, 'precision': PREVIOUS_PRECISION},
        'previous_sim_seconds_per_s_per_core': prev_rate,
        'previous_wall_s_all_repeats': prev_walls,
        'default_over_previous': batch_rate / prev_rate,
        'default_over_previous_median_of_pairs': float(np.median(pair_ratios)),
        'default_over_previous_note': (
            'repeats timed in turn (default, previous, ...); the ratio is of the best of each, '
            'the median is of the ratios of adjacent pairs'),
        'make_paper_hours_estimate': paper_sim_s / (batch_rate * machine_cores) / 3600.0,
        'make_paper_estimate_note': (
            f'{PAPER_EVALUATIONS:,} evaluations of {protocol.duration_s:g} s at this rate on '
            f'all {machine_cores} cores of this machine; an upper bound, since every '
            'evaluation is counted as flying the whole protocol (invalid gaits stop early)'),
        'scalar_kernel_sim_seconds_per_s_per_core': scalar_rate,
        'scalar_kernel_evals_per_s_per_core': scalar_rate / protocol.duration_s,
        'lanes_over_scalar_kernel': batch_rate / scalar_rate,
        'reference_sim_seconds_per_s_per_core': ref_rate,
        'reference_evals_per_s_per_core': ref_rate / protocol.duration_s,
        'reference_note': f'reference timed on a {args.reference_seconds:g} s flight, scaled '
                          f'to the {protocol.duration_s:g} s protocol by simulated seconds',
        'speedup': batch_rate / ref_rate,
        'strips_per_half_wing': 10,
    }
    if args.population < 2 * LANES * cores:
        out['note'] = (f'the lane kernel fills {LANES} lanes per core: populations below '
                       f'{2 * LANES * cores} leave lanes idle and under-state its throughput')
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for key, value in out.items():
            print(f'{key}: {value}')
    return 0


def register_bench(subparsers: argparse._SubParsersAction) -> None:
    """Add ``flap bench``."""
    p = subparsers.add_parser(
        'bench', help='batch-engine throughput: default vs previous configuration',
        description='Batch-engine throughput of the default configuration and of the previous '
        'one (dt 1 ms, float64) side by side, the CPU, and the estimated wall time of '
        '`make paper` on this machine.')
    p.add_argument('--json', action='store_true', help='print JSON')
    p.add_argument('--cores', type=int, default=None, help='threads for the batch engine')
    p.add_argument('--population', type=int, default=64, help='gaits in the batch')
    p.add_argument('--repeats', type=int, default=5,
                   help='timed batch runs of each configuration, in turn (best is reported)')
    p.add_argument('--reference-seconds', type=float, default=0.5,
                   help='simulated seconds for timing the reference')
    p.set_defaults(func=_bench)
