"""Tests of the ROS-free trajectory core: validation, C2 interpolation, splicing, coverage."""

import math

import numpy as np
import pytest

from flap_sim.core.joint_command import (
    SIX_JOINT_NAMES,
    SYMMETRIC_JOINT_NAMES,
    TrajectoryError,
    TrajectoryLimits,
    parse_command,
)
from flap_sim.core.kinematics import joint_angles
from flap_sim.core.sim_config import (
    DESCRIPTIONS,
    FIELD_NAMES,
    SimConfig,
    load_sim_config,
    sim_config_from_mapping,
)
from flap_sim.core.trajectory import TrajectoryBuffer, covered_steps, quintic_hermite

CFG = SimConfig()
LIMITS = TrajectoryLimits(CFG.joint_lower_rad, CFG.joint_upper_rad, max_age_s=1.0,
                          max_horizon_s=100.0, max_points=1000)
GENES = np.array([0.5, 0.4, 0.05, 0.3, 0.25, 0.02, 0.35, 0.3])


def parse(names=SYMMETRIC_JOINT_NAMES, stamp=0.0, tfs=(0.1, 0.2), pos=None, vel=None, acc=None,
          now=0.0):
    n = len(tfs)
    pos = [[0.1] * len(names)] * n if pos is None else pos
    vel = [[]] * n if vel is None else vel
    acc = [[]] * n if acc is None else acc
    return parse_command(names, stamp, tfs, pos, vel, acc, now, LIMITS)


def gait_command(t0, t1, spacing, now, stamp=None):
    times = np.arange(t0, t1 + 1e-9, spacing)
    q, qd, qdd = zip(*(joint_angles(GENES, t) for t in times), strict=True)
    stamp = now if stamp is None else stamp
    return parse_command(SYMMETRIC_JOINT_NAMES, stamp, times - stamp,
                         [list(v) for v in q], [list(v) for v in qd], [list(v) for v in qdd],
                         now, LIMITS)


def test_quintic_hermite_matches_end_conditions_and_derivatives():
    rng = np.random.default_rng(1)
    p0, v0, a0, p1, v1, a1 = (rng.normal(size=(1, 3)) for _ in range(6))
    t0, h = np.array([0.3]), np.array([0.7])
    for t, (p, v, a) in ((0.3, (p0, v0, a0)), (1.0, (p1, v1, a1))):
        q, qd, qdd = quintic_hermite(np.array([t]), t0, h, p0, v0, a0, p1, v1, a1)
        np.testing.assert_allclose(q, p, atol=1e-12)
        np.testing.assert_allclose(qd, v, atol=1e-11)
        np.testing.assert_allclose(qdd, a, atol=1e-10)
    eps = 1e-6
    t = np.array([0.55 - eps, 0.55, 0.55 + eps])
    q, qd, qdd = quintic_hermite(t, np.repeat(t0, 3), np.repeat(h, 3), *(
        np.repeat(v, 3, axis=0) for v in (p0, v0, a0, p1, v1, a1)))
    np.testing.assert_allclose((q[2] - q[0]) / (2 * eps), qd[1], rtol=1e-6)
    np.testing.assert_allclose((qd[2] - qd[0]) / (2 * eps), qdd[1], rtol=1e-6)


def test_symmetric_and_six_names_in_any_order():
    cmd = parse(names=('outer_twist', 'dihedral', 'inner_twist'), pos=[[0.3, 0.1, 0.2]] * 2)
    np.testing.assert_allclose(cmd.q[0], [0.1, 0.2, 0.3])
    names = list(reversed(SIX_JOINT_NAMES))  # outer, outer, inner, inner, di, di
    cmd = parse(names=names, pos=[[0.3, 0.3, 0.2, 0.2, 0.1, 0.1]] * 2)
    np.testing.assert_allclose(cmd.q[1], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(cmd.times_s, [0.1, 0.2])


@pytest.mark.parametrize('kwargs, match', [
    (dict(tfs=()), 'empty'),
    (dict(names=('dihedral', 'inner_twist')), 'joint_names'),
    (dict(names=('dihedral', 'inner_twist', 'elbow')), 'joint_names'),
    (dict(names=('dihedral', 'dihedral', 'inner_twist')), 'duplicates'),
    (dict(pos=[[0.1, 0.1], [0.1, 0.1, 0.1]]), r'points\[0\].positions has 2'),
    (dict(vel=[[0.0] * 3, [0.0] * 2]), r'points\[1\].velocities'),
    (dict(acc=[[0.0] * 4, [0.0] * 4]), r'points\[0\].accelerations'),
    (dict(pos=[[0.1, math.nan, 0.1]] * 2), r'points\[0\].positions\[1\]=nan must be finite'),
    (dict(vel=[[0.0, 0.0, math.inf]] * 2), 'must be finite'),
    (dict(pos=[[math.radians(46), 0.0, 0.0]] * 2), r'\(dihedral\).*outside the joint limits'),
    (dict(pos=[[0.0, 0.0, math.radians(-68)]] * 2), r'\(outer_twist\).*joint limits'),
    (dict(tfs=(0.2, 0.1)), 'increase strictly'),
    (dict(tfs=(-0.1, 0.1)), 'time_from_start must be finite and >= 0'),
    (dict(tfs=(0.1, math.nan)), 'time_from_start'),
    (dict(stamp=5.0, tfs=(0.1, 0.2), now=10.0), 'in the past'),
    (dict(stamp=9.5, tfs=(0.1, 0.2), now=10.0), 'lies in the past'),
    (dict(stamp=0.0, tfs=(0.0,), now=10.0), 'lies in the past'),
    (dict(tfs=(0.1, 200.0)), 'more than 100 s after'),
    (dict(stamp=math.nan), 'header.stamp'),
    (dict(names=SIX_JOINT_NAMES, pos=[[0.1, 0.2, 0.0, 0.0, 0.0, 0.0]] * 2), 'differ'),
    (dict(vel=[[500.0, 0.0, 0.0]] * 2), r'velocities \(dihedral\)'),
    (dict(tfs=tuple(np.arange(1, 1002) * 0.01)), 'at most 1000'),
])
def test_bad_commands_are_rejected_naming_the_field(kwargs, match):
    if 'tfs' in kwargs and 'pos' not in kwargs:
        kwargs['pos'] = [[0.1] * len(kwargs.get('names', SYMMETRIC_JOINT_NAMES))] * len(
            kwargs['tfs'])
    with pytest.raises(TrajectoryError, match=match):
        parse(**kwargs)


def test_missing_rates_are_estimated_and_motion_is_c2():
    buf = TrajectoryBuffer(LIMITS, stop_time_s=0.2)
    times = np.linspace(0.0, 1.0, 21)
    pos = [[0.3 * math.sin(3 * t), 0.1 * t, 0.0] for t in times]
    cmd = parse_command(SYMMETRIC_JOINT_NAMES, 0.0, times + 0.05, pos, [[]] * 21, [[]] * 21,
                        0.0, LIMITS)
    buf.insert(cmd, 0.0)
    q, qd, qdd = buf.sample(np.arange(0.0, 1.4, 1e-3))
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(qdd))
    # Continuity: left and right limits agree at every knot, at the stop and at the hold.
    knots = np.concatenate([[0.0], times + 0.05, [1.05 + 0.2]])
    eps = 1e-9
    left, right = buf.sample(knots - eps), buf.sample(knots + eps)
    for a, b, tol in zip(left, right, (1e-7, 1e-5, 1e-3), strict=True):
        np.testing.assert_allclose(a, b, atol=tol)
    # At rest after the stop segment.
    assert np.allclose(qd[-1], 0.0) and np.allclose(qdd[-1], 0.0)


def test_dense_gait_points_reproduce_the_analytic_gait():
    buf = TrajectoryBuffer(LIMITS)
    buf.insert(gait_command(0.0, 2.0, 0.01, 0.0), 0.0)
    t = np.linspace(0.0, 2.0, 777)
    q, qd, qdd = buf.sample(t)
    exact = [joint_angles(GENES, tt) for tt in t]
    np.testing.assert_allclose(q, [e[0] for e in exact], atol=1e-8)
    np.testing.assert_allclose(qd, [e[1] for e in exact], atol=1e-6)
    np.testing.assert_allclose(qdd, [e[2] for e in exact], atol=1e-3)
    assert buf.covered_until_s == pytest.approx(2.0)


def test_point_at_now_sets_the_state_after_reset():
    buf = TrajectoryBuffer(LIMITS)
    buf.reset(0.0)
    buf.insert(gait_command(0.0, 0.5, 0.01, 0.0), 0.0)
    q, _, _ = buf.sample(0.0)
    np.testing.assert_allclose(q[0], joint_angles(GENES, 0.0)[0])


def test_streamed_chunks_equal_one_long_command():
    whole = TrajectoryBuffer(LIMITS)
    whole.insert(gait_command(0.0, 3.0, 0.01, 0.0), 0.0)
    streamed = TrajectoryBuffer(LIMITS)
    streamed.insert(gait_command(0.0, 1.0, 0.01, 0.0), 0.0)
    streamed.insert(gait_command(1.0, 2.0, 0.01, 0.4), 0.4)   # sent ahead, overlapping a knot
    streamed.prune(1.5)
    t = np.linspace(1.5, 2.0, 101)
    for a, b in zip(whole.sample(t), streamed.sample(t), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    streamed.insert(gait_command(2.0, 3.0, 0.01, 2.0), 2.0)   # sent when waiting at the end
    t = np.linspace(2.0, 3.0, 301)
    for a, b in zip(whole.sample(t), streamed.sample(t), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)


def test_stream_motion_does_not_depend_on_when_chunks_arrive():
    """Chunks on one knot grid, spliced at arbitrary instants inside segments and planned from
    a lagging clock, fly bit for bit the motion of one long command."""
    grid = np.arange(0, 401) * 0.005
    states = [joint_angles(GENES, t) for t in grid]

    def chunk(k0, n, now):
        rows = states[k0:k0 + n]
        return parse_command(SYMMETRIC_JOINT_NAMES, float(grid[k0]), np.arange(n) * 0.005,
                             [list(r[0]) for r in rows], [list(r[1]) for r in rows],
                             [list(r[2]) for r in rows], now, LIMITS)

    whole = TrajectoryBuffer(LIMITS)
    whole.insert(chunk(0, 401, 0.0), 0.0)
    streamed = TrajectoryBuffer(LIMITS)
    streamed.insert(chunk(0, 101, 0.0), 0.0)
    rng = np.random.default_rng(3)
    now = 0.0
    while now < 1.4:
        now += float(rng.uniform(0.01, 0.2))
        k0 = max(int(np.floor(now / 0.005)) - int(rng.integers(0, 4)), 0)  # a lagging clock
        streamed.insert(chunk(k0, 101, now), now)
        t = np.linspace(now, now + 0.2, 97)
        for a, b in zip(whole.sample(t), streamed.sample(t), strict=True):
            np.testing.assert_array_equal(a, b)
        streamed.prune(now)


def test_lockstep_splices_fly_the_same_bits_wherever_the_sim_reads_a_chunk():
    """A lockstep sim steps on its dt, waits at the end of what it has, and reads each chunk
    (stamped at a state, its knots rounded to whole nanoseconds) wherever it then is: at the
    chunk's first knot, or waiting at the last knot of the one before. The joints it samples
    at its stage times (the node's half-step grid) are the same bits either way: a knot put in
    at the step's time (a bit off its nanosecond) or sampled through the stop after the last
    knot gave other last bits, and a lockstep flight through the nodes differed by 1e-14 m."""
    dt = 0.005
    grid = np.arange(0, 1001) * dt
    states = [joint_angles(GENES, t) for t in grid]

    def chunk(k0, now):
        rows = states[k0:k0 + 101]
        return parse_command(SYMMETRIC_JOINT_NAMES, float(grid[k0]), np.arange(101) * dt,
                             [list(r[0]) for r in rows], [list(r[1]) for r in rows],
                             [list(r[2]) for r in rows], now, LIMITS)

    def fly(read_at):
        """Stage-time samples of 850 steps; chunk j (knots 50 j .. 50 j + 100) read at step
        ``read_at(j)``."""
        buf = TrajectoryBuffer(LIMITS)
        buf.insert(chunk(0, 0.0), 0.0)
        due = {read_at(j): 50 * j for j in range(1, 17)}
        out = []
        for s in range(850):
            if s in due:
                buf.insert(chunk(due[s], s * dt), s * dt)
            out.append(buf.sample((0.5 * dt) * (2 * s + np.arange(3))))
            buf.prune((s + 1) * dt)
        return out

    early = fly(lambda j: 50 * j)  # at the chunk's first knot
    waiting = fly(lambda j: 50 * j + 50)  # at the end of the chunk before
    for a, b in zip(early, waiting, strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)


def test_splice_keeps_the_current_state_continuous():
    buf = TrajectoryBuffer(LIMITS)
    buf.insert(gait_command(0.0, 2.0, 0.01, 0.0), 0.0)
    before = buf.sample(0.705)
    pos = [[0.0, 0.0, 0.0]] * 2
    buf.insert(parse_command(SYMMETRIC_JOINT_NAMES, 0.0, [0.5, 1.0], pos, [[]] * 2, [[]] * 2,
                             0.705, LIMITS), 0.705)
    after = buf.sample(0.705)
    for a, b in zip(before, after, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    assert buf.covered_until_s == pytest.approx(1.705)


def test_whipping_splice_is_rejected_and_buffer_unchanged():
    buf = TrajectoryBuffer(LIMITS)
    buf.insert(gait_command(0.0, 1.0, 0.01, 0.0), 0.0)
    state = buf.sample(np.linspace(0, 1.2, 50))
    with pytest.raises(TrajectoryError, match='velocities|accelerations'):
        cmd = parse_command(SYMMETRIC_JOINT_NAMES, 0.0, [1e-5], [[0.7, 1.0, -1.0]], [[]], [[]],
                            0.3, LIMITS)
        buf.insert(cmd, 0.3)
    for a, b in zip(state, buf.sample(np.linspace(0, 1.2, 50)), strict=True):
        np.testing.assert_array_equal(a, b)


def test_late_command_joins_the_held_motion_over_the_blend_time():
    """A stream that resumes after its coverage ran out is blended in, not whipped in."""
    def resumed(blend_s):
        buf = TrajectoryBuffer(LIMITS, blend_s=blend_s)
        buf.insert(gait_command(0.0, 0.5, 0.005, 0.0), 0.0)  # ran out at 0.5 s, held from 0.7
        held = buf.sample(0.9)
        buf.insert(gait_command(0.85, 1.5, 0.005, 0.9, stamp=0.85), 0.9)  # from a stale clock
        return buf, held

    buf, held = resumed(0.1)
    for a, b in zip(held, buf.sample(0.9), strict=True):  # continuous at the junction
        np.testing.assert_allclose(a, b, atol=1e-9)
    t = np.linspace(0.9, 1.0, 201)
    peak = np.abs(buf.sample(t)[1]).max()
    gait_peak = max(np.abs(joint_angles(GENES, x)[1]).max() for x in t)
    assert peak < 5.0 * gait_peak, (peak, gait_peak)
    t = np.linspace(1.0, 1.5, 101)  # after the blend: the commanded gait exactly
    for a, b in zip(buf.sample(t), zip(*(joint_angles(GENES, x) for x in t), strict=True),
                    strict=True):
        np.testing.assert_allclose(a, np.array(b), atol=1e-7)
    try:
        whip, _ = resumed(0.0)  # without the blend: the first 5 ms segment carries the jump
        assert np.abs(whip.sample(np.linspace(0.9, 0.905, 51))[1]).max() > 10 * peak
    except TrajectoryError:
        pass  # or it is too fast to be accepted at all


def test_coverage_and_prune_bound_memory():
    buf = TrajectoryBuffer(LIMITS)
    assert not buf.commanded and buf.covered_until_s == -math.inf
    assert covered_steps(buf.covered_until_s, 0.0, 1e-3, 100) == 0
    buf.insert(gait_command(0.0, 0.5, 0.01, 0.0), 0.0)
    assert covered_steps(buf.covered_until_s, 0.0, 1e-3, 10_000) == 500
    assert covered_steps(buf.covered_until_s, 0.0, 1e-3, 100) == 100
    assert covered_steps(buf.covered_until_s, 0.4995, 1e-3, 100) == 0
    assert covered_steps(buf.covered_until_s, 0.499, 1e-3, 100) == 1
    n = buf.knot_count
    buf.prune(0.25)
    assert buf.knot_count < n and buf.sample(0.3)[0].shape == (1, 3)
    buf.reset(0.0)
    assert buf.knot_count == 1 and not buf.commanded


def test_sim_config_validation_and_yaml():
    with pytest.raises(ValueError, match="mode='warp' not one of realtime, fast, lockstep"):
        SimConfig(mode='warp')
    with pytest.raises(ValueError,
                       match=r'real_time_factor=0.0 outside the allowed range \[0.01, 100\]'):
        SimConfig(real_time_factor=0.0)
    with pytest.raises(ValueError,
                       match=r'fast_chunk_steps=2.5 must be an integer in \[1, 100000\]'):
        SimConfig(fast_chunk_steps=2.5)
    with pytest.raises(ValueError, match='sim: unknown key.s. spam; allowed: '):
        sim_config_from_mapping({'spam': 1})
    for name, bad in (('dt_s', math.nan), ('splice_blend_s', math.inf), ('stop_time_s', True),
                      ('max_individuals', False), ('evaluation_chunk', math.nan)):
        with pytest.raises(ValueError, match=f'{name}=.* must be'):
            SimConfig(**{name: bad})
    with pytest.raises(ValueError, match='publish_state=1 must be true or false'):
        SimConfig(publish_state=1)
    whole = SimConfig(fast_chunk_steps=40.0, evaluation_threads=np.int64(2))
    assert type(whole.fast_chunk_steps) is int and type(whole.evaluation_threads) is int
    assert math.degrees(CFG.dihedral_limit_rad) == pytest.approx(45.0)
    assert math.degrees(CFG.twist_limit_rad) == pytest.approx(67.5)
    assert CFG.state_every_steps == 2  # 100 Hz at 5 ms steps
    assert set(DESCRIPTIONS) == set(FIELD_NAMES)
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / 'config' / 'sim.yaml'
    assert load_sim_config(str(path)) == SimConfig()
