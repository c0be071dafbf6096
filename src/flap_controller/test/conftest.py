"""Fixtures shared by the controller tests."""

import pytest

from flap_controller.core.gait_model import GaitModel, ParameterModel


@pytest.fixture
def demo_model() -> GaitModel:
    """Linear fits through the demo's calibrated gaits at 11 and 15 m/s (fly within ~1 %)."""
    g11 = [0.2195, 0.2961, 0.0187, 0.0031, 0.563, -0.0131, 0.1474, 0.3615]
    g15 = [0.2221, 0.2302, -0.0165, 0.0007, 0.6929, -0.0064, 0.1261, 0.3825]
    names = ('dihedral_amplitude_rad', 'period_s', 'inner_twist_offset_rad',
             'inner_twist_amplitude_rad', 'inner_twist_phase', 'outer_twist_offset_rad',
             'outer_twist_amplitude_rad', 'outer_twist_phase')
    units = {'period_s': 's', 'inner_twist_phase': '1', 'outer_twist_phase': '1'}
    params = {}
    for n, a, b in zip(names, g11, g15, strict=True):
        slope = (b - a) / 4.0
        params[n] = ParameterModel(1, (a - 11.0 * slope, slope), units.get(n, 'rad'))
    return GaitModel((11.0, 15.0), params)
