"""``flap optimize`` and ``flap resume``: NSGA-II gait searches from an experiment spec.

``--backend ros`` (the default) runs the optimizer node in this process: it starts N headless
``sim`` instances (or uses running ones, ``--instances-namespaces``, plus ``--instances N`` it
starts beside them), sends each generation as EvaluateKinematics goals and publishes
/optimizer/generation live. ``--backend local`` evaluates in-process with ``evaluate_batch``
(no ROS). Both give identical results for one seed.
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
from pathlib import Path
from typing import Any

from flap_optimizer.core.backend import Backend, BackendUnavailable
from flap_optimizer.core.config import (
    BACKENDS,
    EXPERIMENTS,
    SEED_MODES,
    ExperimentConfig,
    load_config,
)
from flap_optimizer.core.runner import RunSummary

LOG = logging.getLogger(__name__)


def _add_backend_args(p: argparse.ArgumentParser) -> None:
    p.add_argument('--backend', choices=BACKENDS, help='evaluation backend (default: config, ros)')
    p.add_argument('--instances', type=int,
                   help='sim instances to start / local threads (0 = cores); with '
                        '--instances-namespaces: instances started beside the running ones '
                        "(default 0, the spec's evaluation.instances is not used)")
    p.add_argument('--instances-namespaces', metavar='NS,NS',
                   help='use already running sim instances, e.g. /sim0,/sim1 (with '
                        '--instances N, N more are started and the run uses all of them)')
    p.add_argument('--server-wait', type=float, metavar='S',
                   help='seconds a running instance may take to be found (default: config, '
                        '10; evaluation.server_wait_s)')


def register_optimize(subparsers: Any) -> None:
    """Add ``flap optimize``."""
    p = subparsers.add_parser('optimize', help='run NSGA-II gait searches from a spec',
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--config', required=True, help='experiment spec YAML (config/paper.yaml)')
    p.add_argument('--out', required=True, help='output directory')
    _add_backend_args(p)
    p.add_argument('--runs', type=int, help='runs per experiment')
    p.add_argument('--population', type=int, help='population size')
    p.add_argument('--generations', type=int, help='generations')
    p.add_argument('--seed', type=int, help='master seed')
    p.add_argument('--experiments', help=f'comma-separated subset of {",".join(EXPERIMENTS)}')
    p.add_argument('--seed-gaits', metavar='CSV',
                   help="gaits (front.csv columns, e.g. flap families' families.csv) that open "
                        "the runs' initial populations (implies initial_population: seeded)")
    p.add_argument('--seed-experiments', metavar='EXPERIMENT,...',
                   help='only these experiments start from --seed-gaits (default: all)')
    p.add_argument('--seed-mode', choices=SEED_MODES,
                   help='join: the seed gaits open every run of those experiments; extra_run: '
                        'those experiments get one more run, opened by them, beside runs that '
                        'never see them (default: config, join)')
    p.set_defaults(func=optimize)


def register_resume(subparsers: Any) -> None:
    """Add ``flap resume``."""
    p = subparsers.add_parser('resume', help='continue an interrupted flap optimize output dir')
    p.add_argument('out', help='output directory of flap optimize')
    _add_backend_args(p)
    p.set_defaults(func=resume)


def _evaluation_overrides(args: argparse.Namespace) -> dict[str, Any]:
    return {'evaluation__backend': args.backend, 'evaluation__instances': args.instances,
            'evaluation__server_wait_s': args.server_wait}


def _namespaces(args: argparse.Namespace) -> list[str] | None:
    if not args.instances_namespaces:
        return None
    names = [n.strip() for n in args.instances_namespaces.split(',') if n.strip()]
    for n in names:
        if not n.startswith('/'):
            raise ValueError(f'--instances-namespaces entry {n!r} must start with /')
    return names


def optimize(args: argparse.Namespace) -> int:
    """Run every experiment of the spec, with command-line overrides."""
    config = load_config(args.config)
    experiments = None
    if args.experiments:
        experiments = tuple(e.strip() for e in args.experiments.split(',') if e.strip())
    config = config.with_overrides(
        algorithm__population=args.population, algorithm__generations=args.generations,
        runs__runs=args.runs, runs__master_seed=args.seed, runs__experiments=experiments,
        **_evaluation_overrides(args))
    if args.seed_gaits:
        config = config.with_overrides(algorithm__initial_population='seeded',
                                       algorithm__seed_gaits=str(args.seed_gaits))
    if args.seed_experiments:
        config = config.with_overrides(algorithm__seed_experiments=tuple(
            e.strip() for e in args.seed_experiments.split(',') if e.strip()))
    config = config.with_overrides(algorithm__seed_mode=args.seed_mode)
    return execute(config, Path(args.out), resume=False, namespaces=_namespaces(args),
                   instances=args.instances)


def resume(args: argparse.Namespace) -> int:
    """Continue the runs of an output directory with its saved spec."""
    from flap_optimizer.core.experiment import read_spec

    out = Path(args.out)
    config = read_spec(out).with_overrides(**_evaluation_overrides(args))
    return execute(config, out, resume=True, namespaces=_namespaces(args),
                   instances=args.instances)


def execute(config: ExperimentConfig, out: Path, *, resume: bool,
            namespaces: list[str] | None = None, instances: int | None = None) -> int:
    """Run (or resume) with the configured backend; print a summary per run.

    ``instances`` (``--instances``) with ``namespaces``: sim instances the ros backend starts
    beside the running ones (None = 0); without, the configured ``evaluation.instances``.

    SIGINT or SIGTERM set a stop flag (``stop_on_signals``, the one interruption idiom): the
    run stops after its last finished generation (the ros backend stops dispatching at once),
    the sim instances it started are stopped, exit code 130 and the command that resumes it.
    A backend that cannot start (a sim instance not found): one line, exit code 1."""
    from flap_optimizer.core.runner import Interrupted
    from flap_sim.orchestrator import stop_on_signals

    stop = threading.Event()
    try:
        with stop_on_signals(stop):
            summaries = _run_backend(config, out, resume, namespaces, stop,
                                     instances if namespaces else None)
            if stop.is_set():
                raise Interrupted('stop requested')
    except BackendUnavailable as err:
        print(f'flap: error: {err}', file=sys.stderr)
        return 1
    # KeyboardInterrupt: Ctrl-C before the handlers above were installed (Python's default)
    except (Interrupted, KeyboardInterrupt):
        print(f'interrupted: every finished generation is checkpointed; continue with: '
              f'flap resume {out}', file=sys.stderr)
        return 130
    for s in summaries:
        t = s.timing.as_dict()
        print(f'{s.directory}: {s.generations} generations, {s.evaluations} evaluations, '
              f'front {s.front_size} points, HV {s.hypervolume:.5f}; evaluation '
              f'{t["evaluation_s"]:.1f} s, algorithm {t["algorithm_s"]:.1f} s, '
              f'records {t["io_s"]:.1f} s')
    return 0


def _run_backend(config: ExperimentConfig, out: Path, resume: bool,
                 namespaces: list[str] | None, stop: threading.Event,
                 instances: int | None = None) -> list[RunSummary]:
    from flap_optimizer.bag import write_generation_bag
    from flap_optimizer.core.experiment import run_all

    if config.evaluation.backend == 'local':
        if namespaces:
            raise ValueError('--instances-namespaces needs --backend ros')
        from flap_optimizer.core.backend import LocalBackend

        backend: Backend = LocalBackend(config.evaluation.threads or config.evaluation.instances,
                                        config.aircraft)
        try:
            summaries = run_all(config, out, backend, resume=resume,
                                should_stop=stop.is_set, bag_writer=write_generation_bag)
        finally:
            backend.close()
    else:
        if resume:  # refuse a bad run dir in one line before any sim instance starts
            from flap_optimizer.core.experiment import check_resumable

            check_resumable(config, out)
        from flap_optimizer.ros_session import run_with_ros

        summaries = run_with_ros(config, out, resume=resume, namespaces=namespaces,
                                 instances=instances, stop=stop)
    return summaries
