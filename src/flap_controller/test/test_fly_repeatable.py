"""A lockstep flight through the nodes is the same flight every time, and the same as its
in-process twin (``core.phugoid_flight.fly_schedule``): closed loop (phugoid) and open loop.

Two identical flights run at once (two ROS domains, so each runs beside the other's load and
the controller reads its states at other wall-clock moments): their recorded states agree
sample for sample, and with ``fly_schedule``'s. The controller starts a chunk only where it
reads a state and takes a desired speed at the state of the sim's pause (``controller_node``,
``stream_from_states``, which ``flap fly`` sets); when its timer extended the stream, the same
schedule differed by metres from the first command on (docs/sim_node.md), open loop as well.
"""

import logging
import random

import numpy as np
import pytest

from flap_controller.core.bagio import read_messages
from flap_controller.core.gait_model_file import save_gait_model
from flap_controller.core.phugoid_flight import fly_schedule
from flap_controller.fly import FlightSpec, run_flights

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SCHEDULE = [(0.0, 15.0), (3.0, 11.0), (6.0, 15.0), (9.0, 11.0)]  # a command at three pauses
DURATION_S = 12.0


def _states(bag):
    rows = {}
    for _, _, _, m in read_messages(bag, ('/flight_state',)):
        rows[round(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, 6)] = (m.z, m.vx)
    return rows


@pytest.mark.parametrize('closed_loop', [True, False], ids=['closed_loop', 'open_loop'])
def test_two_runs_of_one_schedule_fly_the_same_states(tmp_path, demo_model, caplog, closed_loop):
    caplog.set_level(logging.WARNING, logger='flap_controller.fly')
    model = tmp_path / 'model.yaml'
    save_gait_model(demo_model, model)
    domain = random.SystemRandom().randint(1, 100)
    specs = [FlightSpec(name=f'run{i}', out_dir=tmp_path / f'run{i}', model=model,
                        schedule=SCHEDULE, duration_s=DURATION_S, closed_loop=closed_loop,
                        domain_id=domain + i, initial_speed_mps=11.0, wall_timeout_s=240.0,
                        controller_params=['closed_loop_mode:=phugoid'] if closed_loop else [])
             for i in range(2)]
    first, second = (_states(bag) for bag in run_flights(specs, 2))
    # the controller told flap fly it had read every state (its last chunk again at the end)
    assert 'did not reach the end' not in caplog.text
    assert len(first) == len(second) >= 1100, (len(first), len(second))
    assert first.keys() == second.keys()
    times = sorted(first)
    a = np.array([first[k] for k in times])
    b = np.array([second[k] for k in times])
    assert np.array_equal(a, b), np.abs(a - b).max(axis=0)  # bit for bit
    twin = fly_schedule(demo_model, SCHEDULE, DURATION_S, initial_speed_mps=11.0,
                        loop=closed_loop)
    flown = {round(float(t), 6): (z, vx) for t, z, vx in zip(twin.t_s, twin.z_m, twin.vx_mps,
                                                            strict=True)}
    c = np.array([flown[k] for k in times])
    assert np.abs(a - c).max() <= 1e-6, np.abs(a - c).max(axis=0)
    assert abs(a[:, 0]).max() > 0.1  # the schedule moved the aircraft (not a trivial match)
