"""A gust through the real sim, controller and recorder: ``flap fly``'s disturbance, recovered
from by the closed loop (the phugoid mode of ``flap fly --closed-loop``), not by the open loop.

The flights of ``test_phugoid.py::test_closed_loop_recovers_from_a_gust_open_loop_does_not``
(same model, speed, gust and duration) through the nodes. Largest wingbeat-averaged speed error
from 10 s after the gust on: in-process 0.08-0.09 m/s closed, 2.1 m/s open; through the nodes
0.16-0.22 and 1.9-2.4 m/s (lockstep, two flights at once on a loaded 2-core machine; the loop's
weights of 2026-12-17 gave 0.18-0.22 m/s closed). Without
the gust the open loop is still 0.75-1 m/s off (its phugoid from the untrimmed start), so the
test also checks that the gust happened: the recorded state jumps by it at its time, and it
knocks the closed loop out of the band before the recovery.
"""

import json
import random
from pathlib import Path

import numpy as np
import pytest

from flap_controller.core import analysis
from flap_controller.core.bagio import read_messages
from flap_controller.core.gait_model_file import save_gait_model
from flap_controller.core.phugoid_flight import Disturbance
from flap_controller.fly import DISTURBANCES_FILE, FlightSpec, run_flights

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SPEED_MPS = 13.0
GUST = Disturbance(8.0, headwind_mps=3.0, pitch_rate_kick_radps=0.3)
DURATION_S = 26.0
BAND = 0.05  # back within +-5 % of the desired speed ...
RECOVERY_S = 10.0  # ... this long after the gust


def states_at(bag: Path, t_s: float) -> list[tuple[float, float]]:
    """(vx, pitch rate) of every /flight_state sample stamped ``t_s``: the sim publishes where
    it pauses itself and again once disturbed."""
    return [(m.vx, m.pitch_rate) for topic, _, _, m in read_messages(bag)
            if topic == '/flight_state'
            and abs(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec - t_s) < 1e-6]


def test_closed_loop_recovers_from_a_gust_through_the_nodes_open_loop_does_not(
        tmp_path, demo_model):
    model = tmp_path / 'model.yaml'  # the model of test_phugoid's in-process gust test
    save_gait_model(demo_model, model)
    domain = random.SystemRandom().randint(1, 100)
    specs = [FlightSpec(name=name, out_dir=tmp_path / name, model=model,
                        schedule=[(0.0, SPEED_MPS)], duration_s=DURATION_S,
                        closed_loop=closed, domain_id=domain + i, initial_speed_mps=SPEED_MPS,
                        wall_timeout_s=240.0, disturbances=[GUST],
                        controller_params=['closed_loop_mode:=phugoid'] if closed else [])
             for i, (name, closed) in enumerate((('closed', True), ('open', False)))]
    bags = run_flights(specs, 2)
    knocked, errors = {}, {}
    for spec, bag in zip(specs, bags, strict=True):
        # the gust was applied, exactly at its time: the state there before and after it
        states = states_at(bag, GUST.t_s)
        assert len(states) >= 2, (spec.name, states)  # the bag holds the gust's samples
        before, after = min(states), max(states)  # (the headwind adds to vx)
        assert after[0] - before[0] == pytest.approx(GUST.headwind_mps, abs=1e-6), spec.name
        assert after[1] - before[1] == pytest.approx(GUST.pitch_rate_kick_radps, abs=1e-6)
        [row] = json.loads((spec.out_dir / DISTURBANCES_FILE).read_text())
        assert row['applied_at_s'] == pytest.approx(GUST.t_s, abs=1e-9), row
        assert spec.note == 'disturbed t=8 s: headwind 3 m/s, pitch-rate kick 0.3 rad/s'
        series = analysis.load_flight(bag)
        assert series.t_s[-1] == pytest.approx(DURATION_S, abs=0.01), spec.name  # flew on
        error = np.abs(analysis.wingbeat_average(series) - SPEED_MPS)
        meanwhile = (series.t_s > GUST.t_s) & (series.t_s < GUST.t_s + RECOVERY_S)
        knocked[spec.name] = float(np.nanmax(error[meanwhile]))
        errors[spec.name] = float(np.nanmax(error[series.t_s >= GUST.t_s + RECOVERY_S]))
    print(f'largest wingbeat-averaged speed error: until {RECOVERY_S:g} s after the gust '
          f'{knocked}, from then on {errors} m/s')
    # a recovery from outside the band (without the gust the closed loop stays within 1 %)
    assert knocked['closed'] > BAND * SPEED_MPS, knocked
    assert errors['closed'] < BAND * SPEED_MPS, errors  # recovered
    assert errors['open'] > BAND * SPEED_MPS, errors  # the phugoid the loop damps: not
    assert errors['open'] > 2.0 * errors['closed'], errors
