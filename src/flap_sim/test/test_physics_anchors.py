"""Vacuum, energy balance, convergence and streamed-joint anchors of docs/physics.md."""

import math
from dataclasses import replace

import numpy as np
import pytest

from flap_sim.core.aircraft import Aircraft
from flap_sim.core.batch import evaluate_batch
from flap_sim.core.dynamics import _points, panel_frames
from flap_sim.core.kinematics import joint_angles
from flap_sim.core.protocol import EvaluationProtocol
from flap_sim.core.simulator import Simulator

GAIT = np.array([math.radians(30.0), 0.25, math.radians(2.0), math.radians(10.0), 0.25,
                 math.radians(1.0), math.radians(15.0), 0.3])
LOOSE = EvaluationProtocol(duration_s=10.0, window_s=1.0, max_pitch_rad=math.pi,
                           min_airspeed_mps=0.0, max_airspeed_mps=1000.0)


def _system_cg(sim: Simulator) -> tuple[float, float]:
    p, ac = sim.params, sim.aircraft
    q, qd, qdd = sim.joints
    pts = _points(panel_frames(q, qd, qdd, p.geometry.quarter_chord_x_m), p.point_span_m,
                  p.point_offset_m, p.point_panel)[0]
    mp = p.point_mass_kg
    sx = 2 * float(np.sum(mp * pts[:, 0])) + ac.body_mass_kg * p.geometry.body_cg_x_m
    sz = 2 * float(np.sum(mp * pts[:, 2]))
    x, z, th = sim.state[:3]
    c, s = math.cos(th), math.sin(th)
    return x + (c * sx - s * sz) / ac.mass_kg, z + (s * sx + c * sz) / ac.mass_kg


def test_vacuum_momentum_parabola_and_zero_net_work():
    sim = Simulator(Aircraft(air_density_kgpm3=0.0), LOOSE)
    period = GAIT[1]
    n = int(round(period / LOOSE.dt_s))
    ts, xs, zs, pnet = [], [], [], []
    for _ in range(n + 1):
        sim.joints = joint_angles(GAIT, sim.t_s)  # joints at the current time for the CG
        ts.append(sim.t_s)
        cx, cz = _system_cg(sim)
        xs.append(cx)
        zs.append(cz)
        sim.step_kinematics(GAIT)
        pnet.append(sim.net_power_w)
    ts, xs, zs = np.array(ts), np.array(xs), np.array(zs)
    lin = np.polyfit(ts, xs, 1)
    assert np.max(np.abs(np.polyval(lin, ts) - xs)) < 1e-6
    quad = np.polyfit(ts, zs, 2)
    assert quad[0] == pytest.approx(-9.81 / 2, rel=1e-5)
    assert np.max(np.abs(np.polyval(quad, ts) - zs)) < 1e-6
    pnet = np.array(pnet)
    work = np.trapezoid(pnet[:n + 1], dx=LOOSE.dt_s) if pnet.size > n else 0.0
    scale = np.sum(np.abs(pnet)) * LOOSE.dt_s
    assert abs(work) < 1e-3 * scale


def test_energy_balance_in_air():
    sim = Simulator(Aircraft(), LOOSE)
    n = int(round(GAIT[1] / LOOSE.dt_s))
    pnet, pair, energy = [], [], []
    for _ in range(n + 1):
        sim.step_kinematics(GAIT)
        loads = sim.last_loads
        pnet.append(sim.net_power_w)
        pair.append(loads.air_power_w)
        energy.append(loads.mech_energy_j)
    dt = LOOSE.dt_s
    mean_net = np.trapezoid(pnet, dx=dt) / (n * dt)
    rhs = (np.trapezoid(pair, dx=dt) + energy[-1] - energy[0]) / (n * dt)
    assert mean_net == pytest.approx(rhs, rel=0.01)


def test_staged_joints_match_analytic():
    """Joints sampled at the stage times (the sim node's streaming) fly the analytic gait."""
    protocol = EvaluationProtocol(duration_s=1.0, window_s=0.5)
    a, b = Simulator(protocol=protocol), Simulator(protocol=protocol)
    n = int(round(1.0 / protocol.dt_s))
    a.step_kinematics_many(GAIT, n)
    t = 0.5 * protocol.dt_s * np.arange(2 * n + 1)
    joints = [np.array([joint_angles(GAIT, tt)[i] for tt in t]) for i in range(3)]
    assert b.step_many_staged(*joints) == n
    np.testing.assert_allclose(b.state, a.state, rtol=1e-12, atol=1e-12)
    assert b.energy_used_j == pytest.approx(a.energy_used_j, rel=1e-12)
    with pytest.raises(ValueError, match=r'\(2n \+ 1, 3\)'):
        b.step_many_staged(joints[0][:2], joints[1][:2], joints[2][:2])


def test_streamed_joints_match_analytic():
    """``step`` holds the acceleration over a step: O(dt^3) in the joints, fine at 1 ms."""
    protocol = EvaluationProtocol(duration_s=1.0, window_s=0.5, dt_s=1e-3)
    a, b = Simulator(protocol=protocol), Simulator(protocol=protocol)
    pa, pb, va, vb = [], [], [], []
    for _ in range(500):
        sa = a.step_kinematics(GAIT)
        sb = b.step(*joint_angles(GAIT, b.t_s))
        pa.append(sa.positive_power_w)
        pb.append(sb.positive_power_w)
        va.append(sa.airspeed_mps)
        vb.append(sb.airspeed_mps)
    assert np.mean(pb) == pytest.approx(np.mean(pa), rel=0.005)
    assert np.mean(vb) == pytest.approx(np.mean(va), rel=0.005)


@pytest.mark.slow
def test_strip_count_and_time_step_convergence():
    gait = np.array([GAIT.copy()])
    gait[0, 1] = 0.4
    protocol = EvaluationProtocol(duration_s=20.0, window_s=5.0, altitude_band_m=1000.0,
                                  max_pitch_rad=math.pi)
    base = evaluate_batch(gait, protocol)[0]
    fine = evaluate_batch(gait, protocol, Aircraft(strips_per_panel=20))[0]
    half = evaluate_batch(gait, replace(protocol, dt_s=0.5e-3))[0]
    assert base.status != 'invalid'
    for other in (fine, half):
        assert other.speed_mps == pytest.approx(base.speed_mps, rel=0.005)
        assert other.power_w == pytest.approx(base.power_w, rel=0.005)
