"""Settings of the sim node as one frozen, validated dataclass (ROS-free)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from flap_sim.core.checks import check_bool, check_choice, check_float, check_int, check_keys
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER
from flap_sim.core.protocol import INITIAL_SPEED_RANGE_MPS

#: Timing modes: wall-clock paced, as fast as possible, or advancing only while commanded.
MODES: tuple[str, ...] = ('realtime', 'fast', 'lockstep')

#: Joint envelope of the design box: |DI| <= a_DI max; |TW| <= |r_TW| max + a_TW max.
DIHEDRAL_LIMIT_RAD = float(DESIGN_UPPER[0])
TWIST_LIMIT_RAD = float(max(abs(DESIGN_LOWER[2]), DESIGN_UPPER[2]) + DESIGN_UPPER[3])

#: Numeric fields: (lower, upper) of the allowed closed range.
RANGES: dict[str, tuple[float, float]] = {
    'real_time_factor': (0.01, 100.0),
    'dt_s': (1e-5, 1e-2),
    'initial_speed_mps': INITIAL_SPEED_RANGE_MPS,
    'state_rate_hz': (1.0, 1000.0),
    'clock_rate_hz': (1.0, 1000.0),
    'update_rate_hz': (1.0, 1000.0),
    'fast_chunk_steps': (1, 100_000),
    'max_steps_per_update': (1, 1_000_000),
    'max_command_age_s': (0.0, 3600.0),
    'max_command_horizon_s': (0.01, 86_400.0),
    'max_trajectory_points': (1, 1_000_000),
    'stop_time_s': (0.001, 10.0),
    'splice_blend_s': (0.0, 1.0),
    'pause_at_s': (-1.0, 1e9),
    'max_joint_rate_radps': (0.1, 1e4),
    'max_joint_accel_radps2': (1.0, 1e7),
    'dihedral_limit_rad': (0.0, math.pi / 2),
    'twist_limit_rad': (0.0, math.pi / 2),
    'evaluation_chunk': (1, 10_000),
    'evaluation_timeout_s': (0.1, 86_400.0),
    'evaluation_threads': (0, 256),
    'max_individuals': (1, 1_000_000),
    'warn_throttle_s': (0.0, 3600.0),
}

#: Fields that must be integers.
INTEGER_FIELDS = frozenset({
    'fast_chunk_steps', 'max_steps_per_update', 'max_trajectory_points', 'evaluation_chunk',
    'evaluation_threads', 'max_individuals'})


@dataclass(frozen=True)
class SimConfig:
    """Every setting of the sim node; these defaults are the only defaults.

    Rates are in simulated time (``state_rate_hz`` 100 publishes every 2 steps of 5 ms);
    ``update_rate_hz`` is the wall-clock tick of the realtime mode. Joint limits are the
    envelope of the design box: dihedral +-45 deg, twists +-67.5 deg (offset +- amplitude).
    """

    mode: str = 'realtime'
    real_time_factor: float = 1.0
    publish_state: bool = True
    publish_clock: bool = True
    dt_s: float = 5e-3
    initial_speed_mps: float = 11.0
    aircraft_file: str = ''
    state_rate_hz: float = 100.0
    clock_rate_hz: float = 100.0
    update_rate_hz: float = 100.0
    fast_chunk_steps: int = 40
    max_steps_per_update: int = 400
    max_command_age_s: float = 1.0
    max_command_horizon_s: float = 3600.0
    max_trajectory_points: int = 200_000
    stop_time_s: float = 0.2
    splice_blend_s: float = 0.1
    pause_at_s: float = -1.0
    max_joint_rate_radps: float = 200.0
    max_joint_accel_radps2: float = 1e5
    dihedral_limit_rad: float = DIHEDRAL_LIMIT_RAD
    twist_limit_rad: float = TWIST_LIMIT_RAD
    evaluation_chunk: int = 128
    evaluation_timeout_s: float = 600.0
    evaluation_threads: int = 1
    max_individuals: int = 100_000
    warn_throttle_s: float = 1.0
    frame_id: str = 'world'
    child_frame_id: str = 'base_link'

    def __post_init__(self) -> None:
        """Validate every field; errors name the field and the allowed range or values."""
        check_choice('mode', self.mode, MODES)
        for name in ('publish_state', 'publish_clock'):
            check_bool(name, getattr(self, name))
        for name in ('aircraft_file', 'frame_id', 'child_frame_id'):
            if not isinstance(getattr(self, name), str):
                raise ValueError(f'{name} must be a string, got {getattr(self, name)!r}')
        for name in ('frame_id', 'child_frame_id'):
            if not getattr(self, name):
                raise ValueError(f'{name} must not be empty')
        for name, (lo, hi) in RANGES.items():
            value = getattr(self, name)
            if name in INTEGER_FIELDS:
                object.__setattr__(self, name, check_int(name, value, int(lo), int(hi)))
            else:
                check_float(name, value, lo, hi)

    @property
    def joint_lower_rad(self) -> np.ndarray:
        """Lower joint limits (DI, TWi, TWe)."""
        return -self.joint_upper_rad

    @property
    def joint_upper_rad(self) -> np.ndarray:
        """Upper joint limits (DI, TWi, TWe)."""
        return np.array([self.dihedral_limit_rad, self.twist_limit_rad, self.twist_limit_rad])

    @property
    def state_every_steps(self) -> int:
        """Steps between two state publications (at least 1)."""
        return max(1, round(1.0 / (self.state_rate_hz * self.dt_s)))

    @property
    def clock_every_steps(self) -> int:
        """Steps between two /clock publications (at least 1)."""
        return max(1, round(1.0 / (self.clock_rate_hz * self.dt_s)))


#: One-line description of each setting (the node's ParameterDescriptors).
DESCRIPTIONS: dict[str, str] = {
    'mode': 'realtime | fast | lockstep (advance only while commands cover the next step)',
    'real_time_factor': 'realtime mode: sim seconds per wall second',
    'publish_state': 'false: pure evaluator, no state, no /clock, no background flight',
    'publish_clock': 'publish /clock (this node drives sim time)',
    'dt_s': 'RK4 step [s]', 'initial_speed_mps': 'speed at reset [m/s]',
    'aircraft_file': "aircraft YAML ('' = built-in)",
    'state_rate_hz': 'odom, joint_states, flight_state rate in sim time [Hz]',
    'clock_rate_hz': '/clock rate in sim time [Hz]',
    'update_rate_hz': 'realtime mode: wall-clock ticks per second',
    'fast_chunk_steps': 'fast/lockstep: steps per tick (callbacks run between ticks)',
    'max_steps_per_update': 'realtime mode: catch-up cap per tick',
    'max_command_age_s': 'joint_command header.stamp may lie this far in the past [s]',
    'max_command_horizon_s': 'last joint_command point at most this far ahead [s]',
    'max_trajectory_points': 'knots in one command and in the buffer',
    'stop_time_s': 'past the last point: decelerate to rest over this time [s]',
    'splice_blend_s': 'a command that does not continue the current motion joins it over '
                      'this time [s] (0: at its next point)',
    'pause_at_s': 'a flight reaching this sim time pauses itself there, as /pause true does, '
                  'and publishes its state [s] (-1: never)',
    'max_joint_rate_radps': 'commanded and interpolated |joint rate| bound [rad/s]',
    'max_joint_accel_radps2': 'commanded and interpolated |joint acceleration| bound',
    'dihedral_limit_rad': 'joint limit |DI| [rad] (design box: 45 deg)',
    'twist_limit_rad': 'joint limit |TWi|, |TWe| [rad] (design box: 67.5 deg)',
    'evaluation_chunk': 'evaluate action: individuals per evaluate_batch call',
    'evaluation_timeout_s': 'evaluate action: wall-clock limit per goal [s]',
    'evaluation_threads': 'evaluate_batch threads (0 = numba default)',
    'max_individuals': 'evaluate action: individuals per goal',
    'warn_throttle_s': 'bad-input warnings at most this often [s]',
    'frame_id': 'world frame (x forward, y left, z up)',
    'child_frame_id': 'body frame (x nose, y left, z up)',
}
#: Settings that cannot change while the node runs.
READ_ONLY = frozenset({'dt_s', 'aircraft_file', 'publish_state', 'frame_id', 'child_frame_id',
                       'evaluation_threads'})

#: Field names in declaration order.
FIELD_NAMES: tuple[str, ...] = tuple(f.name for f in fields(SimConfig))


def sim_config_from_mapping(values: Mapping[str, Any]) -> SimConfig:
    """Build a ``SimConfig`` from a mapping (e.g. a YAML ``ros__parameters`` block).

    Unknown keys raise ``ValueError`` naming them; ints are accepted for float fields.
    """
    check_keys('sim', values, FIELD_NAMES)
    kwargs: dict[str, Any] = {}
    for name, value in values.items():
        if (name in RANGES and name not in INTEGER_FIELDS and isinstance(value, int)
                and not isinstance(value, bool)):
            value = float(value)
        kwargs[name] = value
    return SimConfig(**kwargs)


def load_sim_config(path: str, node_name: str = 'sim') -> SimConfig:
    """Read the ``<node_name>: ros__parameters:`` block of a YAML file into a ``SimConfig``."""
    import yaml

    with open(path, encoding='utf-8') as stream:
        data = yaml.safe_load(stream) or {}
    try:
        block = data[node_name]['ros__parameters']
    except (KeyError, TypeError) as err:
        raise ValueError(f'{path}: no {node_name}: ros__parameters: block') from err
    block = {k: v for k, v in block.items() if k != 'use_sim_time'}
    return sim_config_from_mapping(block)
