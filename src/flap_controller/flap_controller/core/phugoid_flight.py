"""In-process closed-loop flights on the step simulator: what the nodes do, without ROS.

``fly_timeline`` streams a ``KinematicsSwitcher`` timeline into a ``Simulator`` exactly as the
``sim`` node does (joints sampled at every RK4 stage time). ``fly_schedule`` flies a speed
schedule the way the ``controller`` node does: gait changes of the desired speed through the
zero-dihedral switch (and a piecewise model's edge), and, with ``loop=True``, the phugoid loop
of ``core/phugoid.py`` once per wingbeat, its decisions flown ``delay`` beats later (the node
never changes what it has streamed). For the same reason a new desired speed's gait change
starts where the node's stream ends, about one horizon (0.5 s) after the command, not at once:
with the command taking effect 0.05 s after it, as this module first had it, the demo's
schedule completed here while the same model crashed through the nodes (docs/results.md).
With the loop, a far desired speed is reached through stages (``Stages``): gaits of the model
``step_mps`` apart, each flown with the loop designed about its own orbit, the next commanded
once the last wingbeat's mean speed is within ``tolerance`` of the stage's (or after ``max_s``).
A jump from the 20 m/s gait to the 11 m/s one put a gait trimmed for 11 m/s on a wing flying
at 20: it zoomed up and stalled at the pitch guard, or not, depending on which zero crossing
the switch met (docs/results.md); the stages keep each new gait near the orbit its design
assumed, wherever the phugoid is. Disturbances are applied between steps as the node's
``disturb`` service does. Used to choose
and check the gains (far faster than real time) and by the tests; the result is a
``FlightSeries`` for ``core/analysis.py``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from flap_controller.core.config import ControllerConfig, check_range
from flap_controller.core.phugoid import (
    DEFAULT_BOUNDS,
    DEFAULT_ENERGY,
    EnergyShare,
    InputBounds,
    PhugoidDesign,
    PhugoidLoop,
    Tolerances,
    design_loop,
)
from flap_controller.core.speed_plan import SpeedPlan
from flap_controller.core.streaming import StreamPolicy, chunk_end_s, command_time_s
from flap_controller.core.switching import KinematicsSwitcher, SwitchState
from flap_sim.core.sim_config import SimConfig
from flap_sim.core.trajectory import KNOT_EPS_S, quintic_hermite

if TYPE_CHECKING:  # imported where a flight is flown in process: the controller node
    # imports this module and flies none (phugoid.py says why)
    from flap_controller.core.analysis import FlightSeries
    from flap_sim.core.simulator import Simulator


def fly_timeline(sim: Simulator, switcher: KinematicsSwitcher, n: int) -> int:
    """Advance ``sim`` ``n`` steps on the switcher's joints (start, middle, end of each step)."""
    if n <= 0:
        return 0
    dt = sim.protocol.dt_s
    return sim.step_many_staged(*switcher.sample(sim.t_s + 0.5 * dt * np.arange(2 * n + 1)))


def stage_joints(switcher: KinematicsSwitcher, t: np.ndarray, knot_dt_s: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The joints at the times ``t`` as the sim node flies a chunk of the switcher's: its
    quintic Hermite through the knots ``knot_dt_s`` apart."""
    k = np.floor(t / knot_dt_s + 1e-9).astype(np.int64)
    first = int(k[0])
    kq, kqd, kqdd = switcher.sample(np.arange(first, int(k[-1]) + 2) * knot_dt_s)
    i = k - first
    q, qd, qdd = quintic_hermite(t, k * knot_dt_s, np.full(t.size, knot_dt_s), kq[i], kqd[i],
                                 kqdd[i], kq[i + 1], kqd[i + 1], kqdd[i + 1])
    at = np.abs(t - k * knot_dt_s) <= KNOT_EPS_S  # at a knot, the knot (as the sim's buffer)
    q[at], qd[at], qdd[at] = kq[i[at]], kqd[i[at]], kqdd[i[at]]
    return q, qd, qdd


class NodeStream(StreamPolicy):
    """Where the ``controller`` node's stream ends, in its ``phugoid`` mode (state-driven).

    The node starts a chunk only where it reads a state: when the state is within
    ``refill_lead_s`` of the end (``on_state``), after a loop decision or a command
    (``sent_at``); each chunk is ``plan_chunk``'s from the state's time. The first chunk
    starts at t = 0.
    """

    def __init__(self, horizon_s: float, refill_lead_s: float, sample_dt_s: float) -> None:
        super().__init__(refill_lead_s)
        self.horizon_s = float(horizon_s)
        self.sample_dt_s = float(sample_dt_s)
        self.sent_at(0.0)

    def sent_at(self, t_s: float) -> None:
        """A chunk published at the state time ``t_s``."""
        self.covered_until_s = chunk_end_s(t_s, self.sample_dt_s, self.horizon_s)

    def on_state(self, t_s: float) -> None:
        """The refill the node makes on reading the state at ``t_s``, if it makes one."""
        if self.needs_refill(t_s):
            self.sent_at(t_s)


class _Lookahead:
    """The joints from now to the stream's end, sampled at once (nothing can change them any
    more), through the sim's quintic of the knots ``knot_dt_s`` apart."""

    def __init__(self, knot_dt_s: float) -> None:
        self.knot_dt_s = knot_dt_s
        self.first, self.n = 0, 0
        self.joints: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def step(self, sim: Simulator, switcher: KinematicsSwitcher, covered_until_s: float) -> int:
        """One step of ``sim``; its joints sampled afresh up to ``covered_until_s`` when the
        last samples are used up."""
        dt = sim.protocol.dt_s
        if self.joints is None or not 0 <= sim.steps - self.first < self.n:
            self.first, self.n = sim.steps, max(1, round((covered_until_s - sim.t_s) / dt))
            self.joints = stage_joints(switcher, sim.t_s + 0.5 * dt * np.arange(2 * self.n + 1),
                                       self.knot_dt_s)
        j = 2 * (sim.steps - self.first)
        q, qd, qdd = (a[j:j + 3] for a in self.joints)
        return sim.step_many_staged(q, qd, qdd)


def delay_beats(period_s: float, horizon_s: float, lead_s: float) -> int:
    """Wingbeats between a strobe and the first boundary past what the node has streamed."""
    return max(1, math.ceil((horizon_s + lead_s) / period_s - 1e-9))


@dataclass(frozen=True)
class Stages:
    """How the phugoid loop reaches a far desired speed (the controller's ``phugoid_stage_*``).

    ``step_mps``: model speeds at most this far apart (0: the desired speed's gait at once);
    the next stage is commanded once the mean speed of the last wingbeat is within
    ``tolerance`` (a fraction) of the stage's speed, at least ``min_s`` after the stage's loop
    started, or ``max_s`` after it in any case.
    """

    step_mps: float = ControllerConfig.phugoid_stage_mps
    tolerance: float = ControllerConfig.phugoid_stage_tolerance
    max_s: float = ControllerConfig.phugoid_stage_max_s
    min_s: float = 0.5

    def __post_init__(self) -> None:
        """Refuse values outside the documented ranges, naming the field (the controller's
        parameter check)."""
        check_range('step_mps', self.step_mps, 0, 50)
        check_range('tolerance', self.tolerance, 0, 1)
        check_range('max_s', self.max_s, 0, 60)
        check_range('min_s', self.min_s, 0, 60)


@dataclass(frozen=True)
class Disturbance:
    """A gust step or pitch-rate kick at ``t_s`` (as the sim node's ``disturb`` service)."""

    t_s: float
    headwind_mps: float = 0.0
    updraft_mps: float = 0.0
    pitch_rate_kick_radps: float = 0.0


class DesignCache:
    """One design per gait (trimming and linearizing takes about a second)."""

    def __init__(self, tolerances: Tolerances | None = None, horizon_s: float = 0.5,
                 lead_s: float = 0.05) -> None:
        self.tolerances = tolerances or Tolerances()
        self.horizon_s = horizon_s
        self.lead_s = lead_s
        self._designs: dict[tuple[float, ...], PhugoidDesign | None] = {}  # genes + speed
        self.errors: dict[tuple[float, ...], str] = {}

    def get(self, genes: np.ndarray, speed_mps: float) -> PhugoidDesign | None:
        """The design of ``genes`` trimmed from a level start at ``speed_mps`` (the speed
        the gait is to fly: a gait can have several periodic orbits, and the 25 m/s gait of
        the paper-scale model, trimmed from 11 m/s, settled on one at 20.5 m/s, about which
        the loop drove the flight away from 25 m/s); None when it cannot be trimmed or
        stabilized."""
        genes_key = tuple(float(v) for v in genes)
        key = (*genes_key, round(float(speed_mps), 6))
        if key not in self._designs:
            delay = delay_beats(genes_key[1], self.horizon_s, self.lead_s)
            try:
                self._designs[key] = design_loop(np.array(genes_key), delay, self.tolerances,
                                                 initial_speed_mps=float(speed_mps))
            except ValueError as err:
                self._designs[key] = None
                self.errors[key] = str(err)
        return self._designs[key]


class PhugoidRunner:
    """The phugoid loop on a stream of state samples, as the controller node runs it.

    ``on_sample`` takes each measured state ``[z, pitch, vx, vz, pitch_rate]`` at sim time
    ``t``; when a wingbeat boundary ``k p`` of the gait flown lies between the last sample and
    this one, it interpolates the strobe there, updates the loop and plans the next gait with
    ``KinematicsSwitcher.modulate`` ``delay`` beats later, never before ``covered_until_s``
    (what was streamed is never changed). The loop runs only while the last gait of the
    timeline is flown (and, with ``ramping``, not during a ramp); a new desired speed (or
    stage) starts a new loop (new design, integral zero). The altitude held is the first one
    measured after ``reset`` plus ``energy``'s height at the desired speed (or stage).
    ``stage_done`` says when a stage of ``Stages`` has been flown.
    """

    def __init__(self, cache: DesignCache, bounds: InputBounds = DEFAULT_BOUNDS,
                 energy: EnergyShare = DEFAULT_ENERGY, blend_fraction: float = 0.5) -> None:
        self.cache = cache
        self.bounds = bounds
        self.energy = energy
        self.blend_fraction = float(blend_fraction)
        self.reset()

    def reset(self) -> None:
        """Start afresh (simulator reset): altitude reference, loop and samples forgotten."""
        self.z_ref: float | None = None
        self.loop: PhugoidLoop | None = None
        self.desired_mps: float | None = None
        self._prev: tuple[float, np.ndarray] | None = None
        self.updates = 0
        self.loop_since_s: float | None = None  # the strobe at which the loop started
        self.beat_mean_mps = math.nan  # mean vx over the last wingbeat (strobe to strobe)
        self._beat_sum, self._beat_n = 0.0, 0  # vx samples since the last strobe

    def new_desired(self, desired_mps: float) -> None:
        """A new desired speed (or a gait change): the next loop is designed afresh."""
        self.desired_mps = float(desired_mps)
        self.loop = None
        self.loop_since_s = None
        self.beat_mean_mps = math.nan

    def stage_done(self, t_s: float, stages: Stages) -> bool:
        """Whether the stage being flown (the desired speed of ``new_desired``) may end at
        ``t_s``: its loop has run ``stages.min_s`` and the last wingbeat's mean speed is within
        ``stages.tolerance`` of it (and a whole wingbeat was measured), or the loop has run
        ``stages.max_s``."""
        if self.loop_since_s is None or self.desired_mps is None:
            return False
        flown = t_s - self.loop_since_s
        if flown >= stages.max_s:
            return True
        assert self.loop is not None
        close = abs(self.beat_mean_mps - self.desired_mps) <= stages.tolerance * self.desired_mps
        return flown >= max(stages.min_s, self.loop.design.period_s) and close

    def next_stage(self, t_s: float, plan: SpeedPlan, stages: Stages) -> float | None:
        """When the stage flown is done at ``t_s`` (``stage_done``, a ramp of ``plan`` under
        way): the next one's model speed (``plan.advance``), whose loop this runner flies next;
        the caller commands its gait. None otherwise."""
        if plan.goal_mps is None or not self.stage_done(t_s, stages):
            return None
        target = plan.advance()
        self.new_desired(target)
        return target

    def on_sample(self, t_s: float, state: np.ndarray, switcher: KinematicsSwitcher,
                  ramping: bool, covered_until_s: float) -> bool:
        """Take one measurement; return True when a gait change was planned."""
        x = np.asarray(state, dtype=np.float64)
        if x.shape != (5,) or not (math.isfinite(t_s) and np.all(np.isfinite(x))):
            return False
        if self.z_ref is None:
            self.z_ref = float(x[0])
        prev, self._prev = self._prev, (t_s, x)
        if prev is None or t_s <= prev[0] or self.desired_mps is None:
            return False
        if ramping or switcher.state_at(t_s) is not SwitchState.FLYING:
            self.loop = None
            self.loop_since_s = None
            self._beat_sum, self._beat_n = 0.0, 0
            return False
        period = float(switcher.target_genes[1])
        k = math.floor(t_s / period + 1e-9)
        t_k = k * period
        if not prev[0] < t_k <= t_s:
            self._beat_sum += float(x[2])
            self._beat_n += 1
            return False
        if self._beat_n:
            self.beat_mean_mps = self._beat_sum / self._beat_n
        self._beat_sum, self._beat_n = float(x[2]), 1
        if self.loop is None:
            if switcher.segments[-1].t_start_s > t_k:
                return False
            design = self.cache.get(switcher.target_genes, self.desired_mps)
            if design is None:
                return False
            z_ref = self.z_ref + self.energy.height_m(self.desired_mps)
            self.loop = PhugoidLoop(design, z_ref, self.desired_mps, self.bounds)
            self.loop_since_s = t_k
        w = (t_k - prev[0]) / (t_s - prev[0])
        strobe = (1.0 - w) * prev[1] + w * x
        genes = self.loop.update(strobe)
        self.updates += 1
        at = max(t_k + (self.loop.design.delay - 0.01) * period, covered_until_s)
        return switcher.modulate(genes, at, self.blend_fraction * period)


def fly_schedule(model: object, schedule: Sequence[tuple[float, float]], duration_s: float,
                 initial_speed_mps: float = 11.0, loop: bool = True,
                 disturbances: Sequence[Disturbance] = (), cache: DesignCache | None = None,
                 bounds: InputBounds = DEFAULT_BOUNDS, energy: EnergyShare = DEFAULT_ENERGY,
                 zero_threshold_rad: float = math.radians(2.0),
                 min_hold_s: float = 0.05, ramp_dwell_s: float = 2.0,
                 lead_s: float = 0.05, horizon_s: float = 0.5,
                 command_delay_s: float | None = None,
                 stages: Stages | None = None,
                 refill_lead_s: float = ControllerConfig.refill_lead_s) -> FlightSeries:
    """Fly ``schedule`` ((t_s, desired m/s), first at 0) for ``duration_s`` on the simulator.

    ``model`` is a gait model (``load_gait_model``). Returns the flight's series (one sample a
    step; ``periods`` from the gaits flown, ``desired`` from the schedule).
    ``command_delay_s``: how long after a command (a new desired speed, a ramp step) its gait
    change may start, and the loop sees every step; None: as the node (``flap fly`` streams
    from the states, loop or not), at the end of what its state-driven stream
    (``NodeStream``) has sent by then, ``lead_s`` at least, with the states read at the sim
    node's ``state_rate_hz``.
    ``stages``: how the loop reaches a far desired speed (None: ``Stages()``, the node's
    defaults; ``Stages(step_mps=0)``: at once); without the loop a change is one switch (the
    paper's rule), through a piecewise model's edge. ``bounds`` and ``energy``: the loop's
    input bounds and altitude reference (the node's ``phugoid_max_*`` and ``phugoid_energy_*``).
    """
    delay_s = horizon_s if command_delay_s is None else float(command_delay_s)
    if not (math.isfinite(delay_s) and lead_s <= delay_s <= 10.0):
        raise ValueError(f'command_delay_s={delay_s!r} outside the allowed range '
                         f'[lead_s={lead_s:g}, 10] s')
    cache = cache or DesignCache(horizon_s=horizon_s, lead_s=lead_s)
    from flap_sim.core.simulator import Simulator

    sim = Simulator()
    sim.reset(initial_speed_mps)
    dt = sim.protocol.dt_s
    stream = (NodeStream(horizon_s, refill_lead_s, ControllerConfig.sample_dt_s)
              if command_delay_s is None else None)
    every = SimConfig(dt_s=dt).state_every_steps if stream is not None else 1
    ahead = _Lookahead(ControllerConfig.sample_dt_s)

    def command(speed_mps: float, t_s: float) -> None:
        """The gait of ``speed_mps`` commanded at ``t_s``, as the node does."""
        if stream is None:
            switcher.command(model.kinematics(speed_mps), t_s + delay_s)  # type: ignore
            return
        switcher.command(model.kinematics(speed_mps),  # type: ignore[attr-defined]
                         command_time_s(t_s, stream.covered_until_s, lead_s))
        stream.sent_at(t_s)
    stages = stages or Stages()
    staged = loop and stages.step_mps > 0.0
    # with the loop the first gait is the start's (as `flap fly --closed-loop` starts the
    # controller), and the first desired speed a command at t = 0 (through stages, if any)
    v0, _ = model.clamp_speed(  # type: ignore[attr-defined]
        initial_speed_mps if loop else schedule[0][1])
    switcher = KinematicsSwitcher(model.kinematics(v0), zero_threshold_rad,  # type: ignore
                                  min_hold_s)
    # staged: the runner ends each stage (stage_done), never the plan's dwell
    plan = SpeedPlan(v0, model.edge_toward, stages.step_mps if staged else 0.0,  # type: ignore
                     math.inf if staged else ramp_dwell_s, None)
    events = sorted([(float(t), 'speed', v) for t, v in schedule[0 if loop else 1:]]
                    + [(d.t_s, 'disturb', d) for d in disturbances], key=lambda e: e[0])
    runner = PhugoidRunner(cache, bounds, energy)
    runner.new_desired(v0)

    def plan_step(t_s: float) -> None:
        """What the speed plan asks for at ``t_s`` (a ramp's next step), as the node does:
        at each state read with its stream, else once a wingbeat."""
        flying = switcher.state_at(t_s) is SwitchState.FLYING
        step = plan.tick(t_s, switcher.segments[-1].t_start_s if flying else None,
                         float(switcher.active_genes(t_s)[1]))
        if step is not None:
            command(step.speed_mps, t_s)
            runner.new_desired(runner.desired_mps or v0)
    rows: list[tuple[float, float, float, float]] = [(0.0, 0.0, 0.0, initial_speed_mps)]
    periods: list[tuple[float, float]] = [(0.0, float(switcher.target_genes[1]))]
    n_total = round(duration_s / dt)
    while sim.steps < n_total and sim.status == 'ok':
        t = sim.t_s
        while events and events[0][0] <= t + 1e-9:
            _, kind, value = events.pop(0)
            if kind == 'speed':
                desired, _ = model.clamp_speed(value)  # type: ignore[attr-defined]
                target = plan.desire(desired)
                runner.new_desired(target if staged else desired)
                command(target, t)
            elif isinstance(value, Disturbance):
                _disturb(sim, value)
        if stream is None:
            plan_step(t)
        period = float(switcher.target_genes[1])
        nxt = (math.floor(t / period + 0.5 * dt / period) + 1) * period
        if events:
            nxt = min(nxt, events[0][0])
        n = min(max(1, round((nxt - t) / dt)), n_total - sim.steps)
        start = sim.steps
        ts = t + dt * np.arange(1, n + 1)
        record = np.zeros((n, 6))
        for i in range(n):
            flown = (fly_timeline(sim, switcher, 1) if stream is None
                     else ahead.step(sim, switcher, stream.covered_until_s))
            if flown < 1:
                break
            y = record[i] = sim.state
            read = sim.steps % every == 0  # a state, as the node reads it
            if stream is not None and read:
                stream.on_state(sim.t_s)
                plan_step(sim.t_s)
            if loop and read:
                t_state = sim.t_s
                covered = t_state + horizon_s if stream is None else stream.covered_until_s
                if runner.on_sample(t_state, y[1:], switcher,
                                    plan.goal_mps is not None and not staged,
                                    covered) and stream is not None:
                    stream.sent_at(t_state)
                stage = runner.next_stage(t_state, plan, stages) if staged else None
                if stage is not None:
                    command(stage, t_state)
        done = sim.steps - start
        for i in range(done):
            rows.append((float(ts[i]), record[i, 0], record[i, 1], record[i, 3]))
        switcher.advance(sim.t_s, keep_s=2.0)
        report = switcher.pending_report(sim.t_s)
        if report is not None and float(report[1]) != periods[-1][1]:
            periods.append((switcher.reported_since_s, float(report[1])))
    data = np.array(rows)
    desired_list = [(float(t), float(model.clamp_speed(v)[0]))  # type: ignore[attr-defined]
                    for t, v in schedule]
    from flap_controller.core.analysis import FlightSeries

    return FlightSeries(data[:, 0], data[:, 1], data[:, 2], data[:, 3], desired_list, periods,
                        'step simulator')


def _disturb(sim: Simulator, d: Disturbance) -> None:
    sim.disturb(d.headwind_mps, d.updraft_mps, d.pitch_rate_kick_radps)
