"""The phugoid loop's stages through the real sim, controller and recorder (``flap fly
--closed-loop``): the flight starts on the gait of its 11 m/s start, and each far desired speed
(the first one at t = 0, then one in flight) is reached through the model speeds the controller
publishes on ``/model_speed``, each stage's gait flown; the flight ends at the desired speed.
``phugoid_stage_mps:=0`` jumps at once (the in-process twins are in ``test_phugoid.py``)."""

import random

import pytest

from flap_controller.core import analysis
from flap_controller.core.bagio import read_messages
from flap_controller.core.config import ControllerConfig
from flap_controller.core.gait_model_file import save_gait_model
from flap_controller.fly import FlightSpec, run_flights

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: 15 s after the 11 m/s command (with 10 s a CI run on host D ended 4.9 % fast, when where the
#: switches landed still depended on the wall clock; the flight is the same every run now).
DURATION_S = 22.0


def test_a_far_speed_is_reached_through_stages_through_the_nodes(tmp_path, demo_model):
    model = tmp_path / 'model.yaml'
    save_gait_model(demo_model, model)
    domain = random.SystemRandom().randint(1, 100)
    specs = [FlightSpec(name=name, out_dir=tmp_path / name, model=model,
                        schedule=[(0.0, 15.0), (7.0, 11.0)], duration_s=DURATION_S,
                        closed_loop=True, domain_id=domain + i, initial_speed_mps=11.0,
                        wall_timeout_s=240.0,
                        controller_params=['closed_loop_mode:=phugoid', *extra])
             for i, (name, extra) in enumerate((('staged', []),
                                                ('jump', ['phugoid_stage_mps:=0.0'])))]
    bags = run_flights(specs, 2)
    commanded, periods = {}, {}
    for spec, bag in zip(specs, bags, strict=True):
        speeds = [round(m.data, 6) for topic, _, _, m in read_messages(bag)
                  if topic == '/model_speed']
        commanded[spec.name] = [v for i, v in enumerate(speeds) if i == 0 or v != speeds[i - 1]]
        series = analysis.load_flight(bag)
        flown = [round(p, 4) for _, p in series.periods]  # (the loop's changes keep it)
        periods[spec.name] = [p for i, p in enumerate(flown) if i == 0 or p != flown[i - 1]]
        assert series.t_s[-1] == pytest.approx(DURATION_S, abs=0.01), spec.name
        assert analysis.speed_row(series, 11.0, 3.0).abs_error_pct < 3.0, spec.name
    # (the first, latched 11 m/s answer can be replaced before the recorder has joined)
    step = ControllerConfig().phugoid_stage_mps  # the node's default stage (3.75 m/s)
    up, down = 11.0 + step, 15.0 - step  # one stage each way: 11 -> up -> 15 -> down -> 11
    assert 11.0 < down < up < 15.0 < 11.0 + 2 * step, step
    assert commanded['staged'][-4:] == [up, 15.0, down, 11.0], commanded
    assert commanded['jump'][-2:] == [15.0, 11.0] and len(commanded['jump']) <= 3, commanded
    gait = {v: round(float(demo_model.kinematics(v)[1]), 4) for v in (11.0, down, up, 15.0)}
    assert periods['staged'] == [gait[v] for v in (11.0, up, 15.0, down, 11.0)], periods
    assert periods['jump'] == [gait[11.0], gait[15.0], gait[11.0]], periods
