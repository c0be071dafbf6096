"""Frozen configuration dataclasses of the controller and recorder nodes (the only defaults)."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from flap_sim.core.checks import check_choice, check_float

#: ``closed_loop_mode`` values: the PI on the model speed, the wingbeat phugoid loop.
CLOSED_LOOP_MODES: tuple[str, ...] = ('speed_pi', 'phugoid')
#: Joint names for the three symmetric wing joints (DI, TWi, TWe).
JOINTS_3: tuple[str, ...] = ('dihedral', 'inner_twist', 'outer_twist')
#: Joint names when the simulator expects both wings.
JOINTS_6: tuple[str, ...] = tuple(f'{side}_{j}' for side in ('left', 'right') for j in JOINTS_3)


def check_range(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False,
                 integer: bool = False) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is a number (an integer when
    ``integer``; never a bool or a string) in the range ``[lo, hi]`` (``(lo, hi]``)."""
    allowed = f'{"(" if lo_open else "["}{lo}, {hi}]'
    if integer:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ValueError(f'{name} must be an integer in {allowed}, got {value!r}')
    elif isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f'{name} must be a number in {allowed}, got {value!r}')
    ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        raise ValueError(f'{name}={value!r} outside the allowed range {allowed}')


def _check_kind(obj: Any, names: tuple[str, ...], kind: type, what: str) -> None:
    """Raise ``ValueError`` naming the first of ``names`` whose value is not a ``kind``."""
    for name in names:
        value = getattr(obj, name)
        if not isinstance(value, kind):
            raise ValueError(f'{name} must be {what}, got {value!r}')


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of the ``controller`` node (SI; degrees only in ``*_deg`` fields).

    Attributes
    ----------
    model_path : str
        The gait model (``model.yaml`` from ``flap analyze``); required by the node.
    initial_speed_mps : float
        Speed whose gait is flown before any command (clamped into the model's domain).
    zero_threshold_deg : float
        Dihedral band in which a switch may start, [0, 10] degrees.
    min_hold_s : float
        Shortest wing hold during a switch, (0, 1] s.
    sample_dt_s : float
        Spacing of the streamed trajectory points, [0.001, 0.05] s.
    horizon_s : float
        How far ahead of the latest simulation time each trajectory reaches, [0.05, 10] s.
    publish_period_s : float
        Wall-clock period of the re-sent trajectory, [0.005, 1] s.
    refill_lead_s : float
        Re-send as soon as the simulation is within this much of the end of what was sent.
    command_lead_s : float
        A new command takes effect no earlier than this after the latest simulation time, and
        never before the end of the trajectory already sent (so what was sent never changes).
    stream_from_states : bool
        Start a chunk only where a ``flight_state`` is read (coverage running low, a command,
        a ramp step or correction); the timer re-sends the last chunk unchanged. What is
        streamed then depends on the states read, not on when they were read, so a lockstep
        flight is the same whatever the load. Always so in ``phugoid`` mode; ``flap fly`` sets
        it for every flight. False: the wall-clock timer extends the stream (any simulator
        that publishes ``/clock``).
    clock_wait_s : float
        Under use_sim_time, wait this long (wall) for the first /clock before streaming with
        stamp 0 (a lockstep simulator waits at t = 0 without publishing the clock).
    six_joints : bool
        Command ``left_*``/``right_*`` joints (both wings, same angles) instead of three.
    closed_loop : bool
        PI correction of the model input speed from the measured speed.
    kp, ki : float
        PI gains (per m/s of error; ki per second). The defaults are a slow pure integral,
        because each correction is a gait switch and the longitudinal motion is lightly damped
        (docs/design.md, "A slow closed loop", has the measurements behind them).
    max_correction_mps : float
        Bound on the correction added to the desired speed.
    closed_loop_wingbeats : int
        Wingbeats averaged per measurement, and between two corrections.
    closed_loop_deadband_mps : float
        Changes of the model speed smaller than this do not trigger a switch: a switch
        re-excites the phugoid, so the loop switches only for a clear error (docs/design.md,
        "A slow closed loop").
    speed_source : str
        ``flight_state`` (FlightState vx) or ``odom`` (Odometry twist.linear.x).
    closed_loop_mode : str
        ``speed_pi``: the PI correction of the model speed above; ``phugoid``: the wingbeat loop
        of ``core/phugoid.py`` (LQR on the step simulator's wingbeat map around the gait flown;
        it damps the speed-pitch oscillation and holds the altitude of the start by moving the
        dihedral amplitude and the twist offsets at each dihedral zero crossing).
    phugoid_max_amplitude_rad : float
        ``phugoid``: bound on the dihedral amplitude input, [0, 0.2] rad (``phugoid_max_input_rad``
        until 2026-12-18, when it bounded the twist too). 0.04: with 0.02 the demo model's
        20 m/s gait from an 8 m/s start climbed 7.1 m over the memory window (0.6 m with 0.04),
        and a staged schedule crashed at one command delay; 0.1 pushed the 20 m/s gait onto
        another branch (docs/sim_node.md); steady flights never reach it.
    phugoid_max_twist_rad : float
        ``phugoid``: bound on the input of both twist offsets, [0, 0.2] rad. 0.15: slowing from
        20 to 11 m/s the stage gaits meet the wing with 40-60 % more lift than they fly with,
        which only the twist takes away. This, the energy share and the three stage settings
        below were chosen together by a search on two demo models (docs/sim_node.md, "Height
        for speed").
    phugoid_energy_share : float
        ``phugoid``: the altitude held at speed v is the start's plus this share of
        (V^2 - v^2) / 2 g, V = ``phugoid_energy_speed_mps``: a speed change trades height for
        speed instead of the loop fighting the exchange. [0, 1]; 0 holds the start's altitude.
    phugoid_energy_speed_mps : float
        ``phugoid``: the speed V at which the start's altitude itself is held, (0, 100] m/s
        (17, from the search; it lies between the energy middles of the demo's schedule,
        sqrt((8^2 + 20^2) / 2) = 15.2 m/s, and of 8-25 m/s, 18.6 m/s).
    phugoid_input_tolerance_rad : float
        ``phugoid``: Bryson's-rule size of the inputs in the LQR weights, (0, 0.2] rad (the
        speed, altitude and attitude sizes are ``core.phugoid.Tolerances``).
    phugoid_stage_mps : float
        ``phugoid``: a desired speed farther than this is reached through stages, model speeds
        this far apart, each flown with its own loop (``core/phugoid_flight.Stages``); 0: the
        desired speed's gait at once. [0, 50] m/s. The jump from 20 to 11 m/s stalled at the
        pitch guard or not depending on the zero crossing it met (docs/results.md).
    phugoid_stage_tolerance : float
        ``phugoid``: the next stage is commanded once the last wingbeat's mean speed is within
        this fraction of the stage's speed, [0, 1].
    phugoid_stage_max_s : float
        ``phugoid``: ... or once the stage's loop has run this long, [0, 60] s.
    ramp_step_mps : float
        A desired speed farther than this from the model speed is approached in steps of
        this size (``core/ramp.py``); 0 jumps at once, the paper's rule. [0, 50] m/s. Not
        used in ``phugoid`` mode (its stages instead).
    ramp_dwell_s : float
        Flying time of each intermediate gait before the next step, [0, 60] s.
    warn_throttle_s : float
        Throttle period of repeated warnings about rejected commands.
    """

    model_path: str = ''
    initial_speed_mps: float = 11.0
    zero_threshold_deg: float = 2.0
    min_hold_s: float = 0.05
    sample_dt_s: float = 0.005
    horizon_s: float = 0.5
    publish_period_s: float = 0.05
    refill_lead_s: float = 0.25
    command_lead_s: float = 0.05
    clock_wait_s: float = 0.5
    stream_from_states: bool = False
    six_joints: bool = False
    closed_loop: bool = False
    kp: float = 0.0
    ki: float = 0.02
    max_correction_mps: float = 5.0
    closed_loop_wingbeats: int = 40
    closed_loop_deadband_mps: float = 0.3
    speed_source: str = 'flight_state'
    ramp_step_mps: float = 0.0
    ramp_dwell_s: float = 2.0
    closed_loop_mode: str = 'speed_pi'
    phugoid_max_amplitude_rad: float = 0.04
    phugoid_max_twist_rad: float = 0.15
    phugoid_energy_share: float = 0.7
    phugoid_energy_speed_mps: float = 17.0
    phugoid_input_tolerance_rad: float = 0.01
    phugoid_stage_mps: float = 3.75
    phugoid_stage_tolerance: float = 0.15
    phugoid_stage_max_s: float = 2.0
    warn_throttle_s: float = 2.0

    def __post_init__(self) -> None:
        """Check every field's type and range (ValueError names the field and the range)."""
        _check_kind(self, ('model_path', 'speed_source'), str, 'a string')
        _check_kind(self, ('six_joints', 'closed_loop', 'stream_from_states'), bool,
                    'a bool (true or false)')
        check_range('initial_speed_mps', self.initial_speed_mps, 0.0, 200.0)
        check_range('zero_threshold_deg', self.zero_threshold_deg, 0.0, 10.0)
        check_range('min_hold_s', self.min_hold_s, 0.0, 1.0, lo_open=True)
        check_range('sample_dt_s', self.sample_dt_s, 0.001, 0.05)
        check_range('horizon_s', self.horizon_s, 0.05, 10.0)
        check_range('publish_period_s', self.publish_period_s, 0.005, 1.0)
        check_range('refill_lead_s', self.refill_lead_s, 0.0, self.horizon_s)
        check_range('command_lead_s', self.command_lead_s, 0.0, 1.0)
        check_range('clock_wait_s', self.clock_wait_s, 0.0, 60.0)
        check_range('kp', self.kp, 0.0, 10.0)
        check_range('ki', self.ki, 0.0, 10.0)
        check_range('max_correction_mps', self.max_correction_mps, 0.0, 50.0)
        check_range('closed_loop_wingbeats', self.closed_loop_wingbeats, 1, 100, integer=True)
        check_range('closed_loop_deadband_mps', self.closed_loop_deadband_mps, 0.0, 5.0)
        check_range('warn_throttle_s', self.warn_throttle_s, 0.0, 3600.0)
        check_range('ramp_step_mps', self.ramp_step_mps, 0.0, 50.0)
        check_range('ramp_dwell_s', self.ramp_dwell_s, 0.0, 60.0)
        check_range('phugoid_stage_mps', self.phugoid_stage_mps, 0.0, 50.0)
        check_range('phugoid_stage_tolerance', self.phugoid_stage_tolerance, 0.0, 1.0)
        check_range('phugoid_stage_max_s', self.phugoid_stage_max_s, 0.0, 60.0)
        if self.horizon_s < 2 * self.sample_dt_s:
            raise ValueError(f'horizon_s={self.horizon_s} must be >= 2 * sample_dt_s')
        check_choice('closed_loop_mode', self.closed_loop_mode, CLOSED_LOOP_MODES)
        check_float('phugoid_max_amplitude_rad', self.phugoid_max_amplitude_rad, 0.0, 0.2)
        check_float('phugoid_max_twist_rad', self.phugoid_max_twist_rad, 0.0, 0.2)
        check_float('phugoid_energy_share', self.phugoid_energy_share, 0.0, 1.0)
        check_float('phugoid_energy_speed_mps', self.phugoid_energy_speed_mps, 0.0, 100.0,
                    open_lo=True)
        check_float('phugoid_input_tolerance_rad', self.phugoid_input_tolerance_rad, 0.0, 0.2,
                    open_lo=True)
        if self.speed_source not in ('flight_state', 'odom'):
            raise ValueError(
                f"speed_source={self.speed_source!r} must be 'flight_state' or 'odom'")

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names of the published trajectory."""
        return JOINTS_6 if self.six_joints else JOINTS_3

    @property
    def zero_threshold_rad(self) -> float:
        """``zero_threshold_deg`` in radians."""
        return math.radians(self.zero_threshold_deg)


@dataclass(frozen=True)
class RecorderConfig:
    """Parameters of the ``recorder`` node.

    Attributes
    ----------
    output : str
        The bag directory to create (must not exist).
    topics : tuple of str
        Topics to record (absolute or relative to the node namespace); empty = all discovered.
    split_period_s : float
        Wall-clock period after which the current MCAP file is closed (complete, indexed) and a
        new one started, (0, 3600] s: after a SIGKILL everything up to the last closed file is
        readable.
    discovery_period_s : float
        How often the graph is scanned for the recorded topics' types.
    """

    output: str = ''
    topics: tuple[str, ...] = ()
    split_period_s: float = 5.0
    discovery_period_s: float = 0.2

    def __post_init__(self) -> None:
        """Check every field's type and range (ValueError names the field and the range)."""
        _check_kind(self, ('output',), str, 'a string')
        topics = self.topics
        if isinstance(topics, str) or not isinstance(topics, (tuple, list)) or not all(
                isinstance(t, str) for t in topics):
            raise ValueError(f'topics must be a list of strings, got {topics!r}')
        check_range('split_period_s', self.split_period_s, 0.0, 3600.0, lo_open=True)
        check_range('discovery_period_s', self.discovery_period_s, 0.01, 60.0)
        object.__setattr__(self, 'topics', tuple(t for t in topics if t))


def from_mapping(cls: type, values: Mapping[str, Any]) -> Any:
    """Build the config dataclass ``cls`` from a mapping (a ``ros__parameters`` block).

    The one strict dialect of the controller package, as ``flap_sim.core.sim_config``: an
    unknown key raises ``ValueError`` naming it and the known ones; nothing is converted
    except an integer given for a float field (``kp: 1``) and a list for a tuple field, so a
    bool, a string or a fraction where a number, an integer or a bool belongs is refused by
    ``cls.__post_init__`` naming the field and the expected type and range.
    """
    known = [f.name for f in fields(cls)]
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f'unknown {cls.__name__} key(s): {", ".join(map(str, unknown))} '
                         f'(known: {", ".join(known)})')
    kwargs: dict[str, Any] = {}
    for name, value in values.items():
        default = getattr(cls, name)
        if (isinstance(default, float) and isinstance(value, int)
                and not isinstance(value, bool)):
            value = float(value)
        elif isinstance(default, tuple) and isinstance(value, list):
            value = tuple(value)
        kwargs[name] = value
    return cls(**kwargs)
