"""Flight analysis from bags: speed table (paper section IV), speed traces (Fig. 3), transitions.

Conventions (the same as ``flap_sim.core.evaluation``): the steady window is the last
``window_s`` of a flight (or of a schedule step) rounded down to whole wingbeats of the gait
flown at its end; mean speed is ``Delta x / Delta t`` over the window, altitude change
``Delta z`` over the window. Per schedule step (``step_rows``): the settling time, the first
time after the step's command from which the wingbeat-averaged speed stays inside ``+-band`` of
the *desired* speed to the step's end (n/a when it never does); over the step's last
``RESIDUAL_WINDOW_S`` (whole wingbeats), the peak-to-peak of the wingbeat-averaged speed
(``residual_ptp_mps``) and the error of the mean speed (``last_error_pct``); the altitude
change from the command to the step's end; and the whole schedule's largest altitude excursion
from its start (``max_altitude_excursion_m``, the same in every row).
"""

from __future__ import annotations

import csv
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flap_controller.core.bagio import bag_topics, read_messages

LOG = logging.getLogger(__name__)

#: The paper's speed table (section IV): desired -> (average speed, absolute error %).
PAPER_SPEED_TABLE: dict[float, tuple[float, float]] = {
    8.0: (10.15, 27.0), 10.0: (10.64, 6.4), 11.0: (11.23, 2.0), 13.0: (13.45, 3.5),
    15.0: (15.39, 2.6), 20.0: (17.61, 12.0), 25.0: (33.94, 36.0),
}

DEFAULT_PERIOD_S = 0.3
#: The end of a step over which the residual oscillation and the last mean are measured, s.
RESIDUAL_WINDOW_S = 5.0


@dataclass
class FlightSeries:
    """Time series of one recorded flight (sim time in seconds)."""

    t_s: np.ndarray
    x_m: np.ndarray
    z_m: np.ndarray
    vx_mps: np.ndarray
    desired: list[tuple[float, float]] = field(default_factory=list)
    periods: list[tuple[float, float]] = field(default_factory=list)
    source: str = ''

    def period_at(self, t_s: float) -> float:
        """Wingbeat period of the gait active at ``t_s`` (from active_kinematics)."""
        period = self.periods[0][1] if self.periods else DEFAULT_PERIOD_S
        for t, p in self.periods:
            if t <= t_s:
                period = p
        return period

    def desired_at(self, t_s: float) -> float:
        """Desired speed in force at ``t_s`` (NaN if none recorded)."""
        value = math.nan
        for t, v in self.desired:
            if t <= t_s:
                value = v
        return value


def _stamp_s(stamp: Any) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


STATE_TYPE = 'flap_msgs/msg/FlightState'
#: the sim's state topic, whose stamps ``flap fly`` checks for gaps
STATE_TOPIC = '/flight_state'
ODOM_TYPE = 'nav_msgs/msg/Odometry'


def load_flight(path: str | Path) -> FlightSeries:
    """Read a flight bag: FlightState (else Odometry), desired speeds, active kinematics."""
    series = read_flight(path)[1]
    if series is None:
        raise ValueError(f'bag {str(path)!r} has no flight_state or odom samples to analyse')
    return series


def read_flight(path: str | Path) -> tuple[np.ndarray, FlightSeries | None]:
    """One read of a flight bag: the header stamps of every FlightState on ``STATE_TOPIC``
    (whatever its status: what ``stamp_gaps`` checks), and the series ``load_flight`` returns
    (None when there are fewer than two samples to analyse).

    Only the topics the series uses are decoded, and Odometry only when the bag has no
    FlightState with status OK (a lockstep flight's bag holds 6,000 of each a minute; decoding
    the odometry nobody used was a third of the time ``flap fly`` spent after its flights)."""
    topics = bag_topics(path)
    wanted = tuple(t for t, typ in topics.items() if typ == STATE_TYPE
                   or (typ == 'std_msgs/msg/Float64' and t.endswith('desired_speed'))
                   or (typ == 'flap_msgs/msg/WingKinematics' and t.endswith('active_kinematics')))
    states: list[tuple[float, float, float, float]] = []
    stamps: list[float] = []
    desired: list[tuple[float, float]] = []
    periods: list[tuple[float, float]] = []
    for topic, msgtype, t_ns, msg in read_messages(path, wanted):
        if msgtype == STATE_TYPE:
            t = _stamp_s(msg.header.stamp)
            if topic == STATE_TOPIC:
                stamps.append(t)
            if int(msg.status) == 0:
                states.append((t, msg.x, msg.z, msg.vx))
        elif msgtype == 'std_msgs/msg/Float64':
            if math.isfinite(msg.data):
                desired.append((t_ns * 1e-9, float(msg.data)))
        elif math.isfinite(msg.period):  # an active_kinematics report
            periods.append((_report_time_s(msg, t_ns), float(msg.period)))
    source, rows = 'flight_state', states
    if not rows:
        source = 'odom'
        odom = tuple(t for t, typ in topics.items() if typ == ODOM_TYPE)
        for _, _, _, msg in (read_messages(path, odom) if odom else ()):
            p, v = msg.pose.pose.position, msg.twist.twist.linear
            rows.append((_stamp_s(msg.header.stamp), p.x, p.z, v.x))
    t_stamps = np.array(stamps, dtype=np.float64)
    data = np.array(rows, dtype=np.float64).reshape(-1, 4)
    data = data[np.all(np.isfinite(data), axis=1)]
    back = np.nonzero(np.diff(data[:, 0]) < -1e-6)[0]
    if back.size:  # the simulator was reset: analyse what follows the last reset
        data = data[int(back[-1]) + 1:]
    data = data[np.argsort(data[:, 0], kind='stable')]
    if data.shape[0]:
        data = data[np.concatenate([[True], np.diff(data[:, 0]) > 0])]
    if data.shape[0] < 2:
        return t_stamps, None
    # by log time only, stably: two reports logged at one sim time keep their order (sorting
    # the pairs put the smaller period first, as if the new gait had been left again)
    return t_stamps, FlightSeries(data[:, 0], data[:, 1], data[:, 2], data[:, 3],
                                  sorted(desired, key=lambda e: e[0]),
                                  sorted(periods, key=lambda e: e[0]), source)


def _report_time_s(msg: Any, log_time_ns: int) -> float:
    """When a gait report's gait began: its stamp (the controller's, in sim time), else, in a
    bag from before the stamp or from another publisher, when the recorder logged it (that
    depends on when the recorder read the sim's clock: 3.65 or 3.67 s of settling for one
    flight)."""
    stamp = getattr(msg, 'stamp', None)
    if stamp is not None and (stamp.sec or stamp.nanosec):
        return _stamp_s(stamp)
    return log_time_ns * 1e-9


@dataclass(frozen=True)
class WindowStats:
    """Steady statistics over a window of whole wingbeats."""

    t_start_s: float
    t_end_s: float
    mean_mps: float
    altitude_change_m: float


def stamp_gaps(t_s: np.ndarray, end_s: float) -> list[tuple[float, float]]:
    """The stretches of time a periodic series lacks, as (last stamp before, first after):
    where consecutive stamps are more than 1.5 periods apart (the period is the median of the
    positive steps), and a tail that ends more than that before ``end_s`` (the second value is
    then ``end_s``). Fewer than two distinct stamps are one gap, ``(nan, end_s)``."""
    steps = np.diff(t_s)
    positive = steps[steps > 1e-9]
    if positive.size == 0:
        return [(math.nan, float(end_s))]
    limit = 1.5 * float(np.median(positive))
    gaps = [(float(t_s[i]), float(t_s[i + 1])) for i in np.nonzero(steps > limit)[0]]
    if end_s - float(t_s.max()) > limit:
        gaps.append((float(t_s.max()), float(end_s)))
    return gaps


def window_stats(series: FlightSeries, t_end_s: float, window_s: float,
                 t_min_s: float = -math.inf) -> WindowStats:
    """Mean speed and altitude change over the last ``window_s`` before ``t_end_s``."""
    period = series.period_at(t_end_s)
    avail = t_end_s - max(t_min_s, float(series.t_s[0]))
    length = min(window_s, avail)
    n = max(int(math.floor(length / period + 1e-9)), 1)
    span = min(n * period, avail) if avail > 0 else 0.0
    t0 = t_end_s - span
    if span <= 0.0:
        return WindowStats(t0, t_end_s, math.nan, math.nan)
    x0, x1 = np.interp([t0, t_end_s], series.t_s, series.x_m)
    z0, z1 = np.interp([t0, t_end_s], series.t_s, series.z_m)
    return WindowStats(t0, t_end_s, float((x1 - x0) / span), float(z1 - z0))


def wingbeat_average(series: FlightSeries) -> np.ndarray:
    """Speed averaged over the wingbeat ending at each sample (Delta x over one period)."""
    t = series.t_s
    period = np.full(t.shape, series.periods[0][1] if series.periods else DEFAULT_PERIOD_S)
    for t_p, p in series.periods:
        period[t >= t_p] = p
    x0 = np.interp(t - period, t, series.x_m)
    out = (series.x_m - x0) / period
    out[t - period < t[0]] = np.nan
    return out


@dataclass(frozen=True)
class SpeedRow:
    """One line of the speed table."""

    desired_mps: float
    mean_mps: float
    abs_error_pct: float
    altitude_change_m: float
    window_s: float = math.nan
    sim_time_s: float = math.nan
    note: str = ''


def speed_row(series: FlightSeries, desired_mps: float | None, window_s: float,
              note: str = '', t_end_s: float | None = None) -> SpeedRow:
    """The speed-table line of one constant-command flight (window of whole wingbeats).

    The window ends at ``t_end_s`` (the flight's nominal duration) or, without it or past the
    recording, at the last sample: a sim in fast or lockstep mode runs a little past the
    duration before it is paused, by an amount that varies from run to run.
    """
    t_last = float(series.t_s[-1])
    t_end = t_last if t_end_s is None else min(float(t_end_s), t_last)
    stats = window_stats(series, t_end, window_s)
    if not math.isfinite(stats.mean_mps) and t_end < t_last:  # nothing recorded before t_end_s
        t_end = t_last
        stats = window_stats(series, t_end, window_s)
    desired = series.desired_at(t_end) if desired_mps is None else desired_mps
    err = abs(stats.mean_mps - desired) / desired * 100.0 if desired > 0 else math.nan
    if t_end < window_s and not note:
        note = f'flight shorter than the window ({t_end:.1f} s < {window_s:g} s)'
    return SpeedRow(float(desired), stats.mean_mps, err, stats.altitude_change_m,
                    stats.t_end_s - stats.t_start_s, t_end, note)


@dataclass(frozen=True)
class StepRow:
    """Metrics of one schedule step."""

    t_command_s: float
    desired_mps: float
    mean_mps: float
    abs_error_pct: float
    settling_time_s: float
    altitude_change_m: float
    residual_ptp_mps: float = math.nan
    last_error_pct: float = math.nan
    step_altitude_change_m: float = math.nan
    max_altitude_excursion_m: float = math.nan
    #: False when the flight ended (a guard tripped) before the step did: its metrics are NaN.
    complete: bool = True


#: How far before a step's end (s) the recorded flight may stop and the step still count whole.
COMPLETE_TOLERANCE_S = 0.05


def step_rows(series: FlightSeries, window_s: float, band: float = 0.05,
              steps: Sequence[tuple[float, float]] | None = None,
              t_end_s: float | None = None) -> list[StepRow]:
    """Per-step metrics of a flight with in-flight speed changes (see the module doc).

    ``t_end_s`` is the flight's nominal duration (the last step's end); without it the last
    step ends where the recording does. A step the recording stops before (a guard tripped)
    is not measured: its row has ``complete`` False and NaN metrics, but for the altitude
    change over what was flown of it; a mean or settling time over part of a step would
    describe a step that never ended.
    """
    schedule = list(steps) if steps is not None else dedupe_commands(series.desired)
    if not schedule:
        raise ValueError('no desired_speed commands in the bag (pass the schedule)')
    avg = wingbeat_average(series)
    t_last = float(series.t_s[-1])
    rows: list[StepRow] = []
    t_first = min(max(float(schedule[0][0]), float(series.t_s[0])), t_last)
    z_start = float(np.interp(t_first, series.t_s, series.z_m))
    after = series.t_s >= t_first
    excursion = float(np.max(np.abs(series.z_m[after] - z_start))) if after.any() else math.nan
    nominal_last = t_last if t_end_s is None else float(t_end_s)
    for i, (t_cmd, v_des) in enumerate(schedule):
        t_end_nominal = schedule[i + 1][0] if i + 1 < len(schedule) else nominal_last
        t_end = min(t_end_nominal, t_last)
        if t_end_nominal <= t_cmd:
            continue
        if t_last < t_end_nominal - COMPLETE_TOLERANCE_S:
            dz = _altitude_change(series, t_cmd, t_end) if t_end > t_cmd else math.nan
            rows.append(StepRow(t_cmd, v_des, math.nan, math.nan, math.nan, math.nan,
                                math.nan, math.nan, dz, excursion, complete=False))
            continue
        stats = window_stats(series, t_end, window_s, t_min_s=t_cmd)
        mean = stats.mean_mps
        err = abs(mean - v_des) / v_des * 100.0
        mask = (series.t_s >= t_cmd) & (series.t_s <= t_end) & np.isfinite(avg)
        settle = math.nan
        if mask.any() and math.isfinite(mean):
            ts, vs = series.t_s[mask], avg[mask]
            outside = np.abs(vs - v_des) > band * abs(v_des)
            if not outside.any():
                settle = 0.0
            elif not outside[-1]:
                last_out = int(np.nonzero(outside)[0][-1])
                settle = float(ts[last_out + 1] - t_cmd)
        last = window_stats(series, t_end, RESIDUAL_WINDOW_S, t_min_s=t_cmd)
        tail = (series.t_s >= last.t_start_s) & (series.t_s <= t_end) & np.isfinite(avg)
        ptp = float(np.ptp(avg[tail])) if tail.sum() >= 2 else math.nan
        last_err = abs(last.mean_mps - v_des) / v_des * 100.0
        rows.append(StepRow(t_cmd, v_des, mean, err, settle, stats.altitude_change_m, ptp,
                            last_err, _altitude_change(series, t_cmd, t_end), excursion))
    return rows


def _altitude_change(series: FlightSeries, t0_s: float, t1_s: float) -> float:
    """Altitude gained (m) from ``t0_s`` (or the recording's start, if later) to ``t1_s``."""
    z0, z1 = np.interp([max(t0_s, float(series.t_s[0])), t1_s], series.t_s, series.z_m)
    return float(z1 - z0)


def dedupe_commands(desired: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The commands that change the speed: each ``(t_s, speed_mps)`` whose speed differs from
    the one before it (a repeated speed is not a new command)."""
    out: list[tuple[float, float]] = []
    for t, v in desired:
        if not out or out[-1][1] != v:
            out.append((t, v))
    return out


# --------------------------------------------------------------------- writers
def _fmt(v: float, digits: int = 2) -> str:
    return f'{v:.{digits}f}' if math.isfinite(v) else 'n/a'


def _pct(v: float) -> str:
    return f'{v:.1f} %' if math.isfinite(v) else 'n/a'


def write_speed_table(rows: Sequence[SpeedRow], out_dir: str | Path) -> tuple[Path, Path]:
    """Write speed_table.csv and speed_table.md (paper's numbers side by side)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out / 'speed_table.csv', out / 'speed_table.md'
    with csv_path.open('w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['desired_mps', 'mean_mps', 'abs_error_pct', 'altitude_change_m',
                    'window_s', 'sim_time_s', 'note'])
        for r in rows:
            w.writerow([_fmt(r.desired_mps, 3), _fmt(r.mean_mps, 3), _fmt(r.abs_error_pct, 2),
                        _fmt(r.altitude_change_m, 3), _fmt(r.window_s, 3),
                        _fmt(r.sim_time_s, 2), r.note])
    lines = ['| desired (m/s) | mean (m/s) | abs. error | altitude change (m) '
             '| paper mean (m/s) | paper abs. error | note |',
             '| ---: | ---: | ---: | ---: | ---: | ---: | --- |']
    for r in rows:
        paper = PAPER_SPEED_TABLE.get(round(r.desired_mps, 6))
        p_mean, p_err = (f'{paper[0]:.2f}', f'{paper[1]:g} %') if paper else ('-', '-')
        lines.append(f'| {_fmt(r.desired_mps, 1)} | {_fmt(r.mean_mps)} | '
                     f'{_fmt(r.abs_error_pct, 1)} % | {_fmt(r.altitude_change_m)} | '
                     f'{p_mean} | {p_err} | {r.note} |')
    md_path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return csv_path, md_path


def write_step_table(rows: Sequence[StepRow], out_dir: str | Path,
                     band: float = 0.05, ended: str = '') -> tuple[Path, Path]:
    """Write transitions.csv and transitions.md; ``ended`` says how an early end came about
    (the flight's note), written beside the table when a step is incomplete."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out / 'transitions.csv', out / 'transitions.md'
    header = ['t_command_s', 'desired_mps', 'mean_mps', 'abs_error_pct', 'settling_time_s',
              'altitude_change_m', 'residual_ptp_mps', 'last_error_pct',
              'step_altitude_change_m', 'max_altitude_excursion_m', 'complete']
    with csv_path.open('w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([_fmt(r.t_command_s, 3), _fmt(r.desired_mps, 3), _fmt(r.mean_mps, 3),
                        _fmt(r.abs_error_pct, 2), _fmt(r.settling_time_s, 2),
                        _fmt(r.altitude_change_m, 3), _fmt(r.residual_ptp_mps, 3),
                        _fmt(r.last_error_pct, 2), _fmt(r.step_altitude_change_m, 3),
                        _fmt(r.max_altitude_excursion_m, 3), r.complete])
    excursion = rows[0].max_altitude_excursion_m if rows else math.nan
    lines = [f'Settling: the wingbeat-averaged speed stays within +-{band * 100:g} % of the '
             "desired speed to the step's end (n/a: never). Residual peak-to-peak and last "
             f"error: over the step's last {RESIDUAL_WINDOW_S:g} s. Largest altitude excursion "
             f'of the schedule: {_fmt(excursion)} m.', '',
             '| t command (s) | desired (m/s) | mean (m/s) | abs. error | settling (s) '
             '| residual p-p (m/s) | last 5 s error | altitude change over the step (m) |',
             '| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |']
    if not all(r.complete for r in rows):
        first = next(r for r in rows if not r.complete)
        lines[2:2] = [f'**The flight ended before the schedule did**'
                      f"{' (' + ended + ')' if ended else ''}: the steps from "
                      f'{_fmt(first.t_command_s, 1)} s on are not measured (n/a; the altitude '
                      'change is over what was flown of them).', '']
    for r in rows:
        lines.append(f'| {_fmt(r.t_command_s, 1)} | {_fmt(r.desired_mps, 1)} | '
                     f'{_fmt(r.mean_mps)} | {_pct(r.abs_error_pct)} | '
                     f'{_fmt(r.settling_time_s, 1)} | {_fmt(r.residual_ptp_mps)} | '
                     f'{_pct(r.last_error_pct)} | {_fmt(r.step_altitude_change_m)} |')
    md_path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return csv_path, md_path


def plot_speed_traces(flights: Sequence[tuple[float, FlightSeries]], path: str | Path,
                      title: str = 'Speed under the open-loop controller (cf. Fig. 3)') -> Path:
    """Fig. 3: speed vs time for each desired speed (raw vx thin, wingbeat average thick)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax, az) = plt.subplots(2, 1, figsize=(9, 7), sharex=True,
                                 gridspec_kw={'height_ratios': [3, 1]})
    colors = plt.get_cmap('viridis')(np.linspace(0, 0.9, max(len(flights), 1)))
    for (desired, s), c in zip(flights, colors, strict=False):
        ax.plot(s.t_s, s.vx_mps, color=c, lw=0.4, alpha=0.35)
        ax.plot(s.t_s, wingbeat_average(s), color=c, lw=1.6, label=f'desired {desired:g} m/s')
        ax.axhline(desired, color=c, ls='--', lw=0.8)
        az.plot(s.t_s, s.z_m - s.z_m[0], color=c, lw=1.0)
    az.set_ylabel('altitude change (m)')
    az.set_xlabel('simulation time (s)')
    az.grid(alpha=0.3)
    ax.set_ylabel('speed (m/s)')
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_transitions(series: FlightSeries, rows: Sequence[StepRow], path: str | Path) -> Path:
    """Fig. 4: speed during a flight with in-flight speed changes, desired speed as steps."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax, az) = plt.subplots(2, 1, figsize=(9, 7), sharex=True,
                                 gridspec_kw={'height_ratios': [3, 1]})
    az.plot(series.t_s, series.z_m - series.z_m[0], color='C1', lw=1.0)
    az.set_ylabel('altitude change (m)')
    az.set_xlabel('simulation time (s)')
    az.grid(alpha=0.3)
    ax.plot(series.t_s, series.vx_mps, color='0.6', lw=0.4, label='vx')
    ax.plot(series.t_s, wingbeat_average(series), color='C0', lw=1.6, label='wingbeat average')
    if rows:
        ts = [r.t_command_s for r in rows] + [float(series.t_s[-1])]
        vs = [r.desired_mps for r in rows]
        ax.step(ts, vs + [vs[-1]], where='post', color='C3', ls='--', label='desired')
        for r in rows:
            if math.isfinite(r.settling_time_s):
                ax.axvline(r.t_command_s + r.settling_time_s, color='C2', lw=0.6, ls=':')
    for i, (t_p, _) in enumerate(series.periods[1:]):  # new gait flown (active_kinematics)
        ax.axvline(t_p, color='C4', lw=0.8, ls='-.', label='gait switched' if i == 0 else None)
    ax.set_ylabel('speed (m/s)')
    ax.set_title('In-flight speed changes with zero-dihedral switching (cf. Fig. 4)')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
