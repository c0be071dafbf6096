"""The shared value checks: one message form, bools and NaN refused everywhere."""

import math

import numpy as np
import pytest

from flap_sim.core.checks import check_bool, check_choice, check_float, check_int, check_keys


def test_float_range_and_message():
    assert check_float('dt_s', 0.005, 1e-5, 1e-2) == 0.005
    with pytest.raises(ValueError, match=r'dt_s=0\.5 outside the allowed range \[1e-05, 0\.01\]'):
        check_float('dt_s', 0.5, 1e-5, 1e-2)
    with pytest.raises(ValueError, match=r'tol=0 outside the allowed range \(0, 10\]'):
        check_float('tol', 0, 0.0, 10.0, open_lo=True)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf, True, False, '1.0', None])
def test_float_refuses_non_numbers(bad):
    with pytest.raises(ValueError, match='x=.* must be a finite number'):
        check_float('x', bad, 0.0, 1.0)


def test_int_refuses_fractions_and_bools():
    assert check_int('n', 3.0, 1, 5) == 3
    for bad in (2.5, True, math.nan, '3'):
        with pytest.raises(ValueError, match='n=.* must be an integer in \\[1, 5\\]'):
            check_int('n', bad, 1, 5)
    with pytest.raises(ValueError, match=r'n=6 outside the allowed range \[1, 5\]'):
        check_int('n', 6, 1, 5)
    with pytest.raises(ValueError, match=r'n=-1 outside the allowed range \[0, inf\)'):
        check_int('n', -1, 0)


def test_bool_choice_keys():
    assert check_bool('flag', True) is True
    with pytest.raises(ValueError, match='flag=1 must be true or false'):
        check_bool('flag', 1)
    assert check_choice('mode', 'fast', ('fast', 'lockstep')) == 'fast'
    with pytest.raises(ValueError, match='mode=.slow. not one of fast, lockstep'):
        check_choice('mode', 'slow', ('fast', 'lockstep'))
    check_keys('sim', {'a': 1}, ('a', 'b'))
    with pytest.raises(ValueError, match='sim: unknown key.s. c; allowed: a, b'):
        check_keys('sim', {'a': 1, 'c': 2}, ('a', 'b'))


def test_numpy_scalars_are_numbers_and_numpy_bools_are_not():
    assert check_int('n', np.int64(4), 1, 5) == 4 and type(check_int('n', np.int64(4))) is int
    assert check_float('x', np.float32(0.5), 0.0, 1.0) == 0.5
    for bad in (np.bool_(True), np.float64(np.nan)):
        with pytest.raises(ValueError, match='x=.* must be a finite number'):
            check_float('x', bad, 0.0, 1.0)


def test_integer_bounds_print_as_integers():
    with pytest.raises(ValueError, match=r'n=0 outside the allowed range \[1, 1000000\]'):
        check_int('n', 0, 1, 1_000_000)
