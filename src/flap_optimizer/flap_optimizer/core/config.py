"""Experiment spec: YAML -> frozen, validated dataclasses (their defaults are the paper's).

A spec file has up to seven sections, every key optional, unknown keys rejected::

    algorithm:   {population, generations, crossover_prob, crossover_eta, mutation_eta,
                  mutation_prob_var, initial_population: random|seeded}
    protocol:    {duration_s, window_s, dt_s, initial_speed_mps, altitude_band_m}
    runs:        {experiments: [max_speed, min_speed], runs, master_seed}
    evaluation:  {backend: ros|local, instances, threads, chunk_size, goal_timeout_s, retries}
    hypervolume: {speed_min_mps, speed_max_mps, power_ref_w}
    robustness:  {initial_speeds_mps: [], speed_tolerance, altitude_band_m}  (several starts)
    aircraft:    path of an aircraft YAML, or null for the built-in aircraft
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from flap_sim.core.checks import check_choice, check_float, check_int, check_keys
from flap_sim.core.protocol import INITIAL_SPEED_RANGE_MPS, EvaluationProtocol

#: The two searches of the paper, each against minimum power.
EXPERIMENTS: tuple[str, ...] = ('max_speed', 'min_speed')
BACKENDS: tuple[str, ...] = ('ros', 'local')
INITIAL_POPULATIONS: tuple[str, ...] = ('random', 'seeded')
#: how seed gaits enter the seed experiments: 'join' every run's initial population, or
#: 'extra_run': one more run (numbered after the ordinary ones) starts from them
SEED_MODES: tuple[str, ...] = ('join', 'extra_run')


def _store_int(obj: Any, attr: str, where: str, lo: int, hi: int) -> None:
    """Check the integer field ``attr`` of the frozen ``obj``; store it as an int (3.0 -> 3)."""
    object.__setattr__(obj, attr, check_int(f'{where}.{attr}', getattr(obj, attr), lo, hi))


@dataclass(frozen=True)
class AlgorithmConfig:
    """NSGA-II settings. Defaults: the paper's appendix (pop 500, 1000 gen, eta_c 10, eta_m 15,
    mutation rate 0.1 per gene) and, for the crossover probability the paper does not state,
    0.5 per pair: the ``cross_rate`` of sferes2's NSGA-II example parameters, whose other four
    numbers are exactly the paper's (the authors used sferes2)."""

    population: int = 500
    generations: int = 1000
    crossover_prob: float = 0.5
    crossover_eta: float = 10.0
    mutation_eta: float = 15.0
    mutation_prob_var: float = 0.1
    initial_population: str = 'random'
    #: front.csv-style file of gaits that open a seeded initial population (``flap families``)
    seed_gaits: str = ''
    #: the experiments whose runs the seed gaits join (empty: every experiment)
    seed_experiments: tuple[str, ...] = ()
    #: 'join': the seed gaits open every run of those experiments; 'extra_run': those
    #: experiments get one run more, opened by the seed gaits, beside runs that never see them
    seed_mode: str = 'join'

    def __post_init__(self) -> None:
        """Validate; errors name the field and its allowed range."""
        _store_int(self, 'population', 'algorithm', 4, 100_000)
        _store_int(self, 'generations', 'algorithm', 1, 1_000_000)
        check_float('algorithm.crossover_prob', self.crossover_prob, 0.0, 1.0)
        check_float('algorithm.crossover_eta', self.crossover_eta, 0.0, 1000.0)
        check_float('algorithm.mutation_eta', self.mutation_eta, 0.0, 1000.0)
        check_float('algorithm.mutation_prob_var', self.mutation_prob_var, 0.0, 1.0)
        check_choice('algorithm.initial_population', self.initial_population,
                     INITIAL_POPULATIONS)
        if isinstance(self.seed_experiments, str) or not isinstance(self.seed_experiments,
                                                                   (list, tuple)):
            raise ValueError('algorithm.seed_experiments must be a list of experiments, got '
                             f'{self.seed_experiments!r}')
        object.__setattr__(self, 'seed_experiments', tuple(self.seed_experiments))
        for name in self.seed_experiments:
            check_choice('algorithm.seed_experiments', name, EXPERIMENTS)
        if not isinstance(self.seed_gaits, str):
            raise ValueError(f'algorithm.seed_gaits={self.seed_gaits!r} must be a file path')
        if self.seed_gaits and self.initial_population != 'seeded':
            raise ValueError('algorithm.seed_gaits needs algorithm.initial_population: seeded')
        check_choice('algorithm.seed_mode', self.seed_mode, SEED_MODES)


@dataclass(frozen=True)
class RunsConfig:
    """Which experiments, how many independent runs each, and the master seed."""

    experiments: tuple[str, ...] = EXPERIMENTS
    runs: int = 3
    master_seed: int = 20090615

    def __post_init__(self) -> None:
        """Validate; errors name the field and its allowed range."""
        if isinstance(self.experiments, str) or not self.experiments:
            raise ValueError(f'runs.experiments must be a non-empty list of {EXPERIMENTS}, '
                             f'got {self.experiments!r}')
        object.__setattr__(self, 'experiments', tuple(self.experiments))
        for name in self.experiments:
            check_choice('runs.experiments', name, EXPERIMENTS)
        if len(set(self.experiments)) != len(self.experiments):
            raise ValueError(f'runs.experiments has duplicates: {self.experiments!r}')
        _store_int(self, 'runs', 'runs', 1, 1000)
        _store_int(self, 'master_seed', 'runs', 0, 2**63 - 1)


@dataclass(frozen=True)
class EvaluationConfig:
    """How batches are evaluated. ``instances``/``threads`` 0 = one per CPU core; ``chunk_size``
    0 = automatic (one chunk per instance, in whole blocks of the engine's 16 lanes);
    ``server_wait_s``: how long an already running instance (``--instances-namespaces``) may
    take to be discovered before the run stops with a one-line error."""

    backend: str = 'ros'
    instances: int = 0
    threads: int = 0
    chunk_size: int = 0
    goal_timeout_s: float = 600.0
    retries: int = 3
    server_wait_s: float = 10.0

    def __post_init__(self) -> None:
        """Validate; errors name the field and its allowed range."""
        check_choice('evaluation.backend', self.backend, BACKENDS)
        _store_int(self, 'instances', 'evaluation', 0, 256)
        _store_int(self, 'threads', 'evaluation', 0, 256)
        _store_int(self, 'chunk_size', 'evaluation', 0, 100_000)
        check_float('evaluation.goal_timeout_s', self.goal_timeout_s, 1.0, 86_400.0)
        _store_int(self, 'retries', 'evaluation', 0, 100)
        check_float('evaluation.server_wait_s', self.server_wait_s, 0.1, 3600.0)


@dataclass(frozen=True)
class HypervolumeConfig:
    """Fixed hypervolume reference, in physical units; HV is normalized to [0, 1].

    ``max_speed`` measures the area dominated between the front and (speed_min_mps, power_ref_w)
    (more speed, less power is better); ``min_speed`` between the front and (speed_max_mps,
    power_ref_w). The area is divided by (speed_max_mps - speed_min_mps) * power_ref_w.
    """

    speed_min_mps: float = 0.0
    speed_max_mps: float = 40.0
    power_ref_w: float = 500.0

    def __post_init__(self) -> None:
        """Validate; errors name the field and its allowed range."""
        check_float('hypervolume.speed_min_mps', self.speed_min_mps, 0.0, 100.0)
        check_float('hypervolume.speed_max_mps', self.speed_max_mps, self.speed_min_mps + 1e-6,
                    1000.0)
        check_float('hypervolume.power_ref_w', self.power_ref_w, 1e-6, 1e6)


@dataclass(frozen=True)
class RobustnessConfig:
    """Gaits robust to their start (issue 14, the paper's second proposal): with
    ``initial_speeds_mps`` set, every gait is flown from each of these initial speeds (instead of
    the protocol's one) and scored by ``core.robust.combine``: level only if level from every
    start and its mean speeds agree within ``speed_tolerance`` (relative); ``altitude_band_m``
    (when > 0) is the band of the starts other than the protocol's own. Empty: off."""

    initial_speeds_mps: tuple[float, ...] = ()
    speed_tolerance: float = 0.03
    #: altitude band of the starts other than the protocol's own (0: the protocol's band)
    altitude_band_m: float = 0.0

    def __post_init__(self) -> None:
        """Validate; errors name the field and its allowed range."""
        speeds = self.initial_speeds_mps
        if isinstance(speeds, str) or not isinstance(speeds, (list, tuple)):
            raise ValueError('robustness.initial_speeds_mps must be a list of speeds in m/s, '
                             f'got {speeds!r}')
        lo, hi = INITIAL_SPEED_RANGE_MPS
        values = tuple(check_float('robustness.initial_speeds_mps', v, lo, hi) for v in speeds)
        if len(values) == 1 or len(set(values)) != len(values):
            raise ValueError('robustness.initial_speeds_mps needs at least two different '
                             f'speeds (or none: off), got {list(values)!r}')
        if len(values) > 10:
            raise ValueError(f'robustness.initial_speeds_mps holds {len(values)} speeds, '
                             'at most 10 allowed')
        object.__setattr__(self, 'initial_speeds_mps', values)
        check_float('robustness.speed_tolerance', self.speed_tolerance, 0.0, 1.0)
        check_float('robustness.altitude_band_m', self.altitude_band_m, 0.0, 1000.0)

    @property
    def enabled(self) -> bool:
        """True when gaits are scored from several starts."""
        return bool(self.initial_speeds_mps)


@dataclass(frozen=True)
class ExperimentConfig:
    """A whole experiment specification."""

    algorithm: AlgorithmConfig = field(default_factory=AlgorithmConfig)
    protocol: EvaluationProtocol = field(default_factory=EvaluationProtocol)
    runs: RunsConfig = field(default_factory=RunsConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    hypervolume: HypervolumeConfig = field(default_factory=HypervolumeConfig)
    robustness: RobustnessConfig = field(default_factory=RobustnessConfig)
    aircraft: str | None = None

    def __post_init__(self) -> None:
        """Validate the aircraft path type."""
        if self.aircraft is not None and not isinstance(self.aircraft, str):
            raise ValueError(f'aircraft must be a path or null, got {self.aircraft!r}')

    def seeded_run(self, experiment: str, run: int) -> bool:
        """Whether run ``run`` of ``experiment`` starts from the seed gaits."""
        alg = self.algorithm
        if not alg.seed_gaits or (alg.seed_experiments and
                                  experiment not in alg.seed_experiments):
            return False
        return run >= self.runs.runs if alg.seed_mode == 'extra_run' else True

    def run_indices(self, experiment: str) -> range:
        """The runs of ``experiment``: ``runs.runs`` of them, and in 'extra_run' seed mode one
        more for an experiment the seed gaits open."""
        extra = (self.algorithm.seed_mode == 'extra_run' and
                 self.seeded_run(experiment, self.runs.runs))
        return range(self.runs.runs + int(extra))

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (YAML/JSON) that :func:`config_from_mapping` reads back."""
        out = dataclasses.asdict(self)
        out['runs']['experiments'] = list(self.runs.experiments)
        out['algorithm']['seed_experiments'] = list(self.algorithm.seed_experiments)
        out['robustness']['initial_speeds_mps'] = list(self.robustness.initial_speeds_mps)
        return out

    def with_overrides(self, **overrides: Any) -> ExperimentConfig:
        """Copy with ``section__field=value`` overrides (None values are ignored)."""
        data = self.to_dict()
        for key, value in overrides.items():
            if value is None:
                continue
            section, name = key.split('__')
            data[section][name] = value
        return config_from_mapping(data)


_SECTIONS: dict[str, type] = {
    'algorithm': AlgorithmConfig, 'protocol': EvaluationProtocol, 'runs': RunsConfig,
    'evaluation': EvaluationConfig, 'hypervolume': HypervolumeConfig,
    'robustness': RobustnessConfig,
}


def _section(name: str, cls: type, values: Any) -> Any:
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise ValueError(f'{name} must be a mapping, got {values!r}')
    check_keys(name, values, (f.name for f in fields(cls)))
    kwargs = dict(values)
    if cls is RunsConfig and isinstance(kwargs.get('experiments'), list):
        kwargs['experiments'] = tuple(kwargs['experiments'])
    if cls is EvaluationProtocol:
        for key, value in kwargs.items():
            if isinstance(value, int) and not isinstance(value, bool):
                kwargs[key] = float(value)
    for key, value in kwargs.items():
        ftype = str(next(f.type for f in fields(cls) if f.name == key))
        if ftype == 'float' and isinstance(value, int) and not isinstance(value, bool):
            kwargs[key] = float(value)
    try:
        return cls(**kwargs)
    except ValueError as err:
        msg = str(err)
        raise ValueError(msg if msg.startswith(name) else f'{name}.{msg}') from None


def config_from_mapping(data: Any) -> ExperimentConfig:
    """Build an :class:`ExperimentConfig` from parsed YAML; unknown keys are errors."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f'an experiment spec must be a mapping, got {type(data).__name__}')
    check_keys('experiment spec', data, ('aircraft', *_SECTIONS))
    kwargs: dict[str, Any] = {name: _section(name, cls, data.get(name))
                              for name, cls in _SECTIONS.items()}
    return ExperimentConfig(aircraft=data.get('aircraft'), **kwargs)


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate an experiment spec YAML file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f'config file {path} does not exist')
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ValueError(f'config file {path} is not valid YAML: {err}') from None
    try:
        return config_from_mapping(data)
    except ValueError as err:
        raise ValueError(f'config file {path}: {err}') from None


def same_results_config(a: ExperimentConfig, b: ExperimentConfig) -> bool:
    """True when two specs give identical results (the evaluation backend section aside)."""
    return (dataclasses.replace(a, evaluation=EvaluationConfig())
            == dataclasses.replace(b, evaluation=EvaluationConfig()))
