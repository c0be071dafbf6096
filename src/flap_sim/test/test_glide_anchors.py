"""Wings-fixed glide, lift and stall anchors of docs/physics.md (checked first)."""

import dataclasses
import math
import warnings

import numpy as np
import pytest

from flap_sim.core.aero import section_coefficients, stall_scale_rad
from flap_sim.core.aircraft import Aircraft
from flap_sim.core.batch import evaluate_batch
from flap_sim.core.dynamics import evaluate_loads, model_params
from flap_sim.core.protocol import EvaluationProtocol
from flap_sim.core.simulator import initial_alpha_rad
from flap_sim.core.trim import NoGlideTrim, glide_trim, trim_speed

AC = Aircraft()
ZERO = np.zeros(3)


def _cl(alpha: float) -> float:
    return section_coefficients(
        alpha, math.sin(alpha), math.cos(alpha), AC.wing_lift_slope_per_rad,
        AC.zero_lift_angle_rad, AC.profile_drag, 0.0, AC.stall_angle_rad,
        stall_scale_rad(AC.stall_width_rad))[0]


def test_glide_polar_best_lift_to_drag_and_sink():
    speeds = np.arange(7.0, 12.01, 0.1)
    ld = np.array([glide_trim(v).lift_to_drag for v in speeds])
    best = int(np.argmax(ld))
    assert 12.0 <= ld[best] <= 16.0
    assert 7.5 - 0.05 <= speeds[best] <= 8.5 + 0.05
    assert 0.8 <= glide_trim(11.0).sink_mps <= 1.2


def test_glide_trim_at_11_mps_and_tail_trimmed_speed():
    trim = glide_trim(11.0)
    assert math.degrees(trim.alpha_rad) == pytest.approx(2.6, abs=0.3)
    assert trim.lift_to_drag == pytest.approx(11.3, abs=0.5)
    assert trim_speed().speed_mps == pytest.approx(11.0, abs=0.5)


def test_free_glide_wings_fixed_settles_near_trim():
    protocol = EvaluationProtocol(duration_s=60.0, window_s=20.0, altitude_band_m=1000.0)
    (res,) = evaluate_batch(np.array([[0.0, 0.5, 0, 0, 0, 0, 0, 0]]), protocol)
    assert res.status == 'ok'
    sink = -res.altitude_change_m / res.window_s
    assert 10.0 <= res.speed_mps <= 12.0
    assert 0.8 <= sink <= 1.2


def test_level_lift_requirement():
    w = AC.weight_n
    for speed, cl in ((11.0, 0.423), (10.7, 0.447), (8.0, 0.80)):
        need = w / (0.5 * AC.air_density_kgpm3 * speed ** 2 * AC.wing_area_m2)
        assert need == pytest.approx(cl, abs=0.005)


def test_static_lift_all_strips_at_cl_0423():
    params = model_params(Aircraft(tail_area_m2=0.0, fuselage_drag_area_m2=0.0))
    alpha = 0.423 / AC.wing_lift_slope_per_rad + AC.zero_lift_angle_rad
    state = np.array([0.0, 0.0, alpha, 11.0, 0.0, 0.0])
    loads = evaluate_loads(0.0, state, (ZERO, ZERO, ZERO), params, with_joint_loads=False)
    lift = loads.wing_lift_coefficient * 0.5 * AC.air_density_kgpm3 * 11.0 ** 2 * AC.wing_area_m2
    assert lift == pytest.approx(12.75, rel=0.005)


def test_strip_lift_slope():
    assert AC.wing_lift_slope_per_rad == pytest.approx(5.09, abs=0.005)
    h = 1e-6
    slope = (_cl(0.02 + h) - _cl(0.02 - h)) / (2 * h)
    assert slope == pytest.approx(5.09, rel=0.002)


def test_stall_speed():
    alphas = np.radians(np.linspace(0.0, 20.0, 2001))
    cl_max = max(_cl(a) for a in alphas)
    assert 1.0 <= cl_max <= 1.2
    v_stall = math.sqrt(2 * AC.weight_n / (AC.air_density_kgpm3 * AC.wing_area_m2 * cl_max))
    assert 6.5 <= v_stall <= 7.2


def test_polar_is_continuous():
    alphas = np.radians(np.linspace(-90.0, 90.0, 20001))
    cl = np.array([_cl(a) for a in alphas])
    assert np.max(np.abs(np.diff(cl))) < 0.01


def _force_residual(v: float, alpha: float, gamma: float) -> float:
    state = np.array([0.0, 0.0, gamma + alpha, v * math.cos(gamma), v * math.sin(gamma), 0.0])
    loads = evaluate_loads(0.0, state, (ZERO, ZERO, ZERO), model_params(AC),
                           with_joint_loads=False)
    return float(np.max(np.abs(loads.accel_body[:2])))


def test_every_glide_trim_is_an_attached_balanced_glide_without_a_solver_warning():
    """6.75-40 m/s: the forces balance, on the attached-flow branch (angle of attack below the
    stall, flight path between level and vertical), and fsolve's spurious 'not making good
    progress' (13.25, 17.75, 20 m/s, solved to 1e-15) no longer warns. The usual start gave a
    flight path beyond the vertical at 40 m/s."""
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        for v in [*np.arange(6.75, 40.01, 0.5), 13.25, 17.75, 20.0, 40.0]:
            trim = glide_trim(float(v))
            assert _force_residual(float(v), trim.alpha_rad, trim.flight_path_rad) < 1e-9, v
            assert trim.alpha_rad < AC.stall_angle_rad, v
            assert -0.5 * math.pi < trim.flight_path_rad < 0.0, v
    assert glide_trim(40.0).flight_path_rad == pytest.approx(-1.2647, abs=1e-3)


@pytest.mark.parametrize('speed', [3.0, 4.0, 5.0, 6.0, 6.5, 41.0])
def test_no_glide_trim_below_the_stall_or_beyond_the_terminal_dive(speed):
    """Where no attached glide balances the forces the solver's last iterate was returned (a
    90 deg nose-up attitude at 3-4 m/s, a 62 deg deep stall at 5 m/s): now an error naming the
    speed and the edge, which carries the trim there."""
    with pytest.raises(NoGlideTrim, match=rf'at {speed:g} m/s: (below the stall|beyond the '
                       r'terminal dive), whose edge is \d+\.\d\d m/s') as err:
        glide_trim(speed)
    edge = err.value.limit
    assert (6.5 < edge.speed_mps < 6.8) if speed < 11.0 else (40.0 < edge.speed_mps < 42.0)
    assert _force_residual(edge.speed_mps, edge.alpha_rad, edge.flight_path_rad) < 1e-9
    assert edge.alpha_rad < AC.stall_angle_rad


def test_a_start_below_the_stall_takes_the_attitude_of_the_stall_edge():
    """The protocol's start (and a sim reset) below the stall: the edge glide's angle of attack,
    the same for every such speed, under the stall angle (was 90 deg at 4 m/s)."""
    edge = initial_alpha_rad(AC, 6.64)
    for v in (3.0, 4.0, 5.0, 6.0):
        assert initial_alpha_rad(AC, v) == edge
    assert 0.15 < edge < AC.stall_angle_rad
    assert initial_alpha_rad(AC, 11.0) == glide_trim(11.0).alpha_rad


def test_no_tail_trimmed_glide_is_an_error_not_the_solvers_last_iterate():
    """A tail incidence of 0.1 rad (allowed: +-0.3) leaves no speed where the pitching moment
    balances too; fsolve's last iterate (6.1 m/s, no glide there) was passed on."""
    with pytest.raises(RuntimeError, match='no tail-trimmed wings-fixed glide'):
        trim_speed(dataclasses.replace(AC, tail_incidence_rad=0.1))


def test_the_stall_edge_of_a_heavier_aircraft_scales_with_the_root_of_its_mass():
    """Three times the mass: the edge at sqrt(3) x 6.65 m/s, found from the nearest speed that
    has a trim (11 m/s, the walk's start before, has none for this aircraft)."""
    heavy = dataclasses.replace(AC, mass_kg=3.0 * AC.mass_kg)
    with pytest.raises(NoGlideTrim, match='below the stall') as err:
        glide_trim(11.0, heavy)
    light_edge = glide_trim(6.65).speed_mps
    assert err.value.limit.speed_mps == pytest.approx(math.sqrt(3.0) * light_edge, abs=0.05)
    assert initial_alpha_rad(heavy, 11.0) == err.value.limit.alpha_rad
