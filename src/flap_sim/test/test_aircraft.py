"""Aircraft parameters: validation and the YAML loader."""

import math
from pathlib import Path

import pytest

from flap_sim.core.aircraft import Aircraft, aircraft_from_mapping, load_aircraft, wing_geometry

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'aircraft.yaml'


def test_shipped_yaml_equals_defaults():
    assert load_aircraft(str(CONFIG)) == Aircraft()
    assert load_aircraft(None) == Aircraft()


def test_unknown_key_rejected(tmp_path):
    path = tmp_path / 'a.yaml'
    path.write_text('span_m: 1.9\nwingspan: 2\n')
    with pytest.raises(ValueError, match='wingspan'):
        load_aircraft(str(path))


def test_out_of_range_names_field():
    with pytest.raises(ValueError, match=r'mass_kg=-1.0 outside the allowed range \[0.01, 100\]'):
        Aircraft(mass_kg=-1.0)
    with pytest.raises(ValueError, match='aircraft: unknown key.s. wingspan; allowed: '):
        aircraft_from_mapping({'wingspan': 2.0})


@pytest.mark.parametrize('name, bad', [('span_m', math.nan), ('tail_arm_m', math.inf),
                                       ('profile_drag', True), ('lift_slope_per_rad', math.nan),
                                       ('strips_per_panel', True), ('strips_per_panel', 2.5)])
def test_nan_inf_bools_and_fractions_are_refused(name, bad):
    with pytest.raises(ValueError, match=f'{name}=.* must be'):
        Aircraft(**{name: bad})


def test_whole_float_strip_count_is_stored_as_int():
    ac = Aircraft(strips_per_panel=5.0)
    assert type(ac.strips_per_panel) is int and ac == Aircraft()


def test_cg_is_origin_and_masses():
    ac = Aircraft()
    geo = wing_geometry(ac)
    assert ac.body_mass_kg == pytest.approx(0.9)
    assert geo.strip_mass_kg.sum() == pytest.approx(0.2)
    wing_x = 2 * sum(m * (geo.quarter_chord_x_m - 0.25 * geo.chord_m) for m in geo.strip_mass_kg)
    assert wing_x + ac.body_mass_kg * geo.body_cg_x_m == pytest.approx(0.0, abs=1e-12)
