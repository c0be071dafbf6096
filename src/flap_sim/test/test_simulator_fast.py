"""Compiled step-by-step Simulator == numpy reference Simulator; block stepping; guards; reset."""

import math
from dataclasses import astuple, replace

import numpy as np
import pytest

from flap_sim.core.batch import evaluate_batch
from flap_sim.core.evaluation import REASON_NONE, REASON_NONFINITE, window_steps
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, joint_angles
from flap_sim.core.protocol import EvaluationProtocol
from flap_sim.core.simulator import Simulator, Snapshot

GAIT = np.array([math.radians(30.0), 0.25, math.radians(2.0), math.radians(10.0), 0.25,
                 math.radians(1.0), math.radians(15.0), 0.3])
PROTOCOL = EvaluationProtocol(duration_s=2.0, window_s=1.0)
REL = 1e-9


def _random(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return DESIGN_LOWER + rng.random((n, 8)) * (DESIGN_UPPER - DESIGN_LOWER)


def _streamed_joints(genes: np.ndarray, n: int, dt: float) -> tuple[np.ndarray, ...]:
    """(q, qd, qdd) rows of a gait at the step starts, with a slow extra ramp on the twists."""
    rows = [joint_angles(genes, k * dt) for k in range(n)]
    q, qd, qdd = (np.array([r[i] for r in rows]) for i in range(3))
    t = dt * np.arange(n)
    q[:, 1:] += 0.05 * t[:, None] ** 2  # not a sinusoid: the held acceleration matters
    qd[:, 1:] += 0.1 * t[:, None]
    qdd[:, 1:] += 0.1
    return q, qd, qdd


def _fly(sim: Simulator, n: int, genes: np.ndarray | None = None,
         joints: tuple[np.ndarray, ...] | None = None) -> np.ndarray:
    """Step ``n`` times one call at a time; rows (state..., ppos, pnet, energy)."""
    rows = []
    for k in range(n):
        snap = sim.step_kinematics(genes) if joints is None else sim.step(
            *(v[k] for v in joints))
        rows.append((*sim.state, snap.positive_power_w, snap.net_power_w, snap.energy_used_j))
        if sim.reason_code != REASON_NONE:
            break
    return np.array(rows)


def _close(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape
    scale = np.maximum(np.max(np.abs(b), axis=0), 1e-3)  # per column (powers cross zero)
    assert np.all(np.abs(a - b) <= REL * scale), np.max(np.abs(a - b) / scale)


@pytest.mark.parametrize('mode', ['analytic', 'streamed'])
def test_numba_equals_reference(mode):
    n = 500
    for genes in (GAIT, *_random(2, 3)):
        fast, ref = Simulator(protocol=PROTOCOL), Simulator(protocol=PROTOCOL, engine='reference')
        joints = None if mode == 'analytic' else _streamed_joints(genes, n, PROTOCOL.dt_s)
        a, b = _fly(fast, n, genes, joints), _fly(ref, n, genes, joints)
        _close(a, b)
        assert (fast.steps, fast.trip_step, fast.reason_code) == (
            ref.steps, ref.trip_step, ref.reason_code)
        sa, sb = fast.snapshot(), ref.snapshot()
        assert (sa.status, sa.reason, sa.t_s) == (sb.status, sb.reason, sb.t_s)
        _close(np.array([astuple(sa)[1:9]]), np.array([astuple(sb)[1:9]]))
        _close(np.array(sa.joint_q_rad + sa.joint_qd_radps), np.array(sb.joint_q_rad
                                                                      + sb.joint_qd_radps))
        la, lb = fast.last_loads, ref.last_loads
        _close(np.array([la.air_power_w, la.mech_energy_j, *la.joint_power_w]),
               np.array([lb.air_power_w, lb.mech_energy_j, *lb.joint_power_w]))


def test_step_many_equals_repeated_step():
    n = 300
    joints = _streamed_joints(GAIT, n, PROTOCOL.dt_s)
    one, many = Simulator(protocol=PROTOCOL), Simulator(protocol=PROTOCOL)
    rows = _fly(one, n, joints=joints)
    record = np.zeros((n, 3))
    assert many.step_many(joints[0][:100], joints[1][:100], joints[2][:100], record[:100]) == 100
    assert many.step_many(*(v[100:] for v in joints), record=record[100:]) == n - 100
    assert np.array_equal(many.state, one.state)
    assert np.array_equal(record, rows[:, 6:])
    assert many.snapshot() == one.snapshot()
    assert many.steps == one.steps == n
    assert many.t_s == one.t_s == n * PROTOCOL.dt_s


def test_step_kinematics_many_equals_repeated_step_kinematics():
    n = 300
    one, many = Simulator(protocol=PROTOCOL), Simulator(protocol=PROTOCOL)
    rows = _fly(one, n, GAIT)
    record = np.zeros((n, 3))
    assert many.step_kinematics_many(GAIT, n, record) == n
    assert np.array_equal(many.state, one.state)
    assert np.array_equal(record, rows[:, 6:])
    assert many.snapshot() == one.snapshot()
    assert many.step_kinematics_many(GAIT, 0) == 0


@pytest.mark.parametrize('engine', ['numba', 'reference'])
def test_guards_trip_at_the_same_step(engine):
    tight = replace(PROTOCOL, max_pitch_rad=0.05)
    ref = Simulator(protocol=tight, engine='reference')
    rows = _fly(ref, 400, GAIT)
    assert ref.status == 'invalid' and ref.reason_code != REASON_NONE
    sims = [Simulator(protocol=tight), Simulator(protocol=tight, engine=engine)]
    _close(_fly(sims[0], 400, GAIT), rows)
    assert sims[1].step_kinematics_many(GAIT, 400) == ref.steps == ref.trip_step - 1
    for sim in sims:
        assert (sim.steps, sim.trip_step, sim.reason_code) == (
            ref.steps, ref.trip_step, ref.reason_code)
        assert sim.snapshot().reason == ref.snapshot().reason
        assert 'pitch' in sim.snapshot().reason
        before = sim.snapshot()
        assert sim.step_kinematics(GAIT) == before  # no-op once tripped
        assert sim.step(np.zeros(3), np.zeros(3), np.zeros(3)) == before
        assert sim.step_kinematics_many(GAIT, 10) == 0
        assert sim.step_many(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3))) == 0
        assert sim.snapshot() == before


def test_non_finite_input_trips_in_both_engines():
    bad = (np.array([0.0, math.nan, 0.0]), np.zeros(3), np.zeros(3))
    for engine in ('numba', 'reference'):
        sim = Simulator(protocol=PROTOCOL, engine=engine)
        sim.step(np.zeros(3), np.zeros(3), np.zeros(3))
        snap = sim.step(*bad)
        assert sim.reason_code == REASON_NONFINITE and sim.trip_step == 2 and sim.steps == 1
        assert snap.status == 'invalid' and all(math.isfinite(v) for v in astuple(snap)[1:9])


def test_reset_repeats_the_flight_exactly():
    sim = Simulator(protocol=PROTOCOL)
    fresh = sim.snapshot()
    first = _fly(sim, 200, GAIT)
    for speed in (None, 12.5, None):
        start = sim.reset(speed)
        if speed is None:
            assert start == fresh
            assert np.array_equal(_fly(sim, 200, GAIT), first)
        else:
            assert start.vx_mps == speed and start.t_s == 0.0 and start.energy_used_j == 0.0
            assert sim.last_loads is None and sim.steps == 0 and sim.trip_step == -1
            _fly(sim, 50, GAIT)
    tight = Simulator(protocol=replace(PROTOCOL, max_pitch_rad=0.05))
    tight.step_kinematics_many(GAIT, 1000)
    assert tight.status == 'invalid'
    tight.reset()
    assert tight.status == 'ok' and tight.snapshot().reason == ''
    with pytest.raises(ValueError, match='initial_speed_mps'):
        sim.reset(2.0)


def test_full_flight_matches_the_batch_engine():
    protocol = PROTOCOL
    for genes in (GAIT, *_random(2, 11)):
        n_steps, k_ws = window_steps(protocol, float(genes[1]))
        sim = Simulator(protocol=protocol)
        sim.step_kinematics_many(genes, k_ws)
        x_ws = sim.state[0]
        record = np.zeros((n_steps - k_ws, 3))
        done = sim.step_kinematics_many(genes, n_steps - k_ws, record)
        batch = evaluate_batch(genes[None, :], protocol, kernel='scalar')[0]
        if sim.reason_code != REASON_NONE:
            assert batch.status == 'invalid'
            assert batch.reason == sim.snapshot().reason
            continue
        assert done == n_steps - k_ws
        speed = (sim.state[0] - x_ws) / (done * protocol.dt_s)
        assert speed == pytest.approx(batch.speed_mps, rel=REL)
        assert np.mean(record[:, 0]) == pytest.approx(batch.power_w, rel=REL)
        assert np.mean(record[:, 1]) == pytest.approx(batch.net_power_w, rel=REL, abs=1e-9)


def test_bad_arguments_raise_value_errors():
    with pytest.raises(ValueError, match='engine'):
        Simulator(engine='gpu')
    sim = Simulator(protocol=PROTOCOL)
    with pytest.raises(ValueError):
        sim.step(np.zeros(2), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match='genes'):
        sim.step_kinematics(np.zeros(7))
    with pytest.raises(ValueError, match='shape'):
        sim.step_many(np.zeros((3, 3)), np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match='record'):
        sim.step_kinematics_many(GAIT, 5, np.zeros((4, 3)))
    assert sim.steps == 0


def test_inputs_tuples_and_lists_and_snapshot_is_a_plain_dataclass():
    a, b = Simulator(protocol=PROTOCOL), Simulator(protocol=PROTOCOL)
    q, qd, qdd = joint_angles(GAIT, 0.0)
    sa = a.step(tuple(q), list(qd), qdd.tolist())
    sb = b.step(q, qd, qdd)
    assert sa == sb
    assert Snapshot(*astuple(sa)) == sa
    moved = replace(sa, x_m=1.0)
    assert moved.x_m == 1.0 and moved.z_m == sa.z_m and isinstance(moved, Snapshot)
    with pytest.raises(AttributeError):
        sa.x_m = 2.0  # type: ignore[misc]
    state = a.state
    state[0] = 99.0
    assert a.state[0] != 99.0  # state reads as a copy
