"""Experiment spec: YAML -> frozen, validated dataclasses (their defaults are the paper's).

A spec file has up to six sections, every key optional, unknown keys rejected::

    algorithm:   {population, generations, crossover_prob, crossover_eta, mutation_eta,
                  mutation_prob_var, initial_population: random|seeded}
    protocol:    {duration_s, window_s, dt_s, initial_speed_mps, altitude_band_m}
    runs:        {experiments: [max_speed, min_speed], runs, master_seed}
    evaluation:  {backend: ros|local, instances, threads, chunk_size, goal_timeout_s, retries}
    hypervolume: {speed_min_mps, speed_max_mps, power_ref_w}
    aircraft:    path of an aircraft YAML, or null for the built-in aircraft
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from flap_sim.core.protocol import EvaluationProtocol

#: The two searches of the paper, each against minimum power.
EXPERIMENTS: tuple[str, ...] = ('max_speed', 'min_speed')
BACKENDS: tuple[str, ...] = ('ros', 'local')
INITIAL_POPULATIONS: tuple[str, ...] = ('random', 'seeded')


def _check_range(name: str, value: float, lo: float, hi: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f'{name} must be a finite number in [{lo:g}, {hi:g}], got {value!r}')
    if not lo <= value <= hi:
        raise ValueError(f'{name}={value!r} outside the allowed range [{lo:g}, {hi:g}]')


def _check_int(name: str, value: int, lo: int, hi: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f'{name} must be an integer in [{lo}, {hi}], got {value!r}')
    _check_range(name, value, lo, hi)


def _check_choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f'{name}={value!r} not one of {", ".join(choices)}')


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

    def __post_init__(self) -> None:
        """Validate; errors name the field and its allowed range."""
        _check_int('algorithm.population', self.population, 4, 100_000)
        _check_int('algorithm.generations', self.generations, 1, 1_000_000)
        _check_range('algorithm.crossover_prob', self.crossover_prob, 0.0, 1.0)
        _check_range('algorithm.crossover_eta', self.crossover_eta, 0.0, 1000.0)
        _check_range('algorithm.mutation_eta', self.mutation_eta, 0.0, 1000.0)
        _check_range('algorithm.mutation_prob_var', self.mutation_prob_var, 0.0, 1.0)
        _check_choice('algorithm.initial_population', self.initial_population,
                      INITIAL_POPULATIONS)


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
            _check_choice('runs.experiments', name, EXPERIMENTS)
        if len(set(self.experiments)) != len(self.experiments):
            raise ValueError(f'runs.experiments has duplicates: {self.experiments!r}')
        _check_int('runs.runs', self.runs, 1, 1000)
        _check_int('runs.master_seed', self.master_seed, 0, 2**63 - 1)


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
        _check_choice('evaluation.backend', self.backend, BACKENDS)
        _check_int('evaluation.instances', self.instances, 0, 256)
        _check_int('evaluation.threads', self.threads, 0, 256)
        _check_int('evaluation.chunk_size', self.chunk_size, 0, 100_000)
        _check_range('evaluation.goal_timeout_s', self.goal_timeout_s, 1.0, 86_400.0)
        _check_int('evaluation.retries', self.retries, 0, 100)
        _check_range('evaluation.server_wait_s', self.server_wait_s, 0.1, 3600.0)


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
        _check_range('hypervolume.speed_min_mps', self.speed_min_mps, 0.0, 100.0)
        _check_range('hypervolume.speed_max_mps', self.speed_max_mps, self.speed_min_mps + 1e-6,
                     1000.0)
        _check_range('hypervolume.power_ref_w', self.power_ref_w, 1e-6, 1e6)


@dataclass(frozen=True)
class ExperimentConfig:
    """A whole experiment specification."""

    algorithm: AlgorithmConfig = field(default_factory=AlgorithmConfig)
    protocol: EvaluationProtocol = field(default_factory=EvaluationProtocol)
    runs: RunsConfig = field(default_factory=RunsConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    hypervolume: HypervolumeConfig = field(default_factory=HypervolumeConfig)
    aircraft: str | None = None

    def __post_init__(self) -> None:
        """Validate the aircraft path type."""
        if self.aircraft is not None and not isinstance(self.aircraft, str):
            raise ValueError(f'aircraft must be a path or null, got {self.aircraft!r}')

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (YAML/JSON) that :func:`config_from_mapping` reads back."""
        out = dataclasses.asdict(self)
        out['runs']['experiments'] = list(self.runs.experiments)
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
}


def _section(name: str, cls: type, values: Any) -> Any:
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise ValueError(f'{name} must be a mapping, got {values!r}')
    known = {f.name for f in fields(cls)}
    for key in values:
        if key not in known:
            raise ValueError(f'unknown key {name}.{key} (allowed: {", ".join(sorted(known))})')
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
    for key in data:
        if key not in _SECTIONS and key != 'aircraft':
            raise ValueError(f'unknown key {key} (allowed: aircraft, {", ".join(_SECTIONS)})')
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
