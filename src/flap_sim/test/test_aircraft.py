"""Aircraft parameters: validation and the YAML loader."""

from pathlib import Path

import pytest

from flap_sim.core.aircraft import Aircraft, load_aircraft, wing_geometry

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
    with pytest.raises(ValueError, match='mass_kg'):
        Aircraft(mass_kg=-1.0)


def test_cg_is_origin_and_masses():
    ac = Aircraft()
    geo = wing_geometry(ac)
    assert ac.body_mass_kg == pytest.approx(0.9)
    assert geo.strip_mass_kg.sum() == pytest.approx(0.2)
    wing_x = 2 * sum(m * (geo.quarter_chord_x_m - 0.25 * geo.chord_m) for m in geo.strip_mass_kg)
    assert wing_x + ac.body_mass_kg * geo.body_cg_x_m == pytest.approx(0.0, abs=1e-12)
