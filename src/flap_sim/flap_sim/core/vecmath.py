"""Vectorizable atan2, exp and sin/cos: plain arithmetic that LLVM can turn into SIMD code.

numba's ``math.atan2``/``exp``/``sin`` are calls into libm, which stop the loop vectorizer (this
llvmlite has no SVML). These replacements use only +, *, /, sqrt, floor, selects and a small
bit cast, so a loop over population lanes that calls them vectorizes. They are accurate to about
one ulp over the ranges the model uses (tested against ``math`` in test_batch_reference.py):

* ``atan2``: octant reduction to |t| <= tan(pi/8) with one division, degree-11 polynomial in
  t^2 (Chebyshev fit, max error 7e-18 relative);
* ``exp``: e^x = 2^n e^r, n = round(x / ln 2) (2^n built from its bits), Cody-Waite ln 2,
  degree-13 Taylor polynomial for |r| <= ln(2) / 2; x clamped to +-600 (2^n stays normal);
* ``sin_cos``: Cody-Waite reduction by pi/2 (3 parts, exact for |x| < 2^20), Taylor
  polynomials on [-pi/4, pi/4].

``atan2_f32`` and ``exp_f32`` are their float32 counterparts (every constant a float32, so
the arithmetic stays in single precision and a 256-bit register holds 8 lanes instead of 4):
the same reductions with a degree-3 polynomial for atan (least-squares fit on Chebyshev
nodes, 8e-8 relative) and a degree-7 Taylor polynomial for exp (clamped to +-80).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from flap_sim.core import cpu_target  # noqa: F401  (the target features, before any compile)

_PIO2_1 = 1.570796325802803  # pi/2 = _PIO2_1 + _PIO2_2 + _PIO2_3 (30-bit leading parts)
_PIO2_2 = 9.920935791635221e-10
_PIO2_3 = 5.170182981794105e-19
_TWO_OVER_PI = 0.6366197723675814
_PI = math.pi
_PI_2 = 0.5 * math.pi
_PI_4 = 0.25 * math.pi
_TAN_PI_8 = 0.41421356237309503

# atan(t) = t + t z P(z), z = t^2, |t| <= tan(pi/8)
(_A0, _A1, _A2, _A3, _A4, _A5, _A6, _A7, _A8, _A9, _A10, _A11) = (
    -0.33333333333333304, 0.19999999999984483, -0.14285714283340095, 0.11111110943075414,
    -0.09090902462162717, 0.07692147187624086, -0.06664153069390481, 0.05856253080904278,
    -0.05082889951977005, 0.039486426664427816, -0.020527556648834138, 0.002065303503364972)

EXP_MIN = -600.0
EXP_MAX = 600.0
_LOG2E = 1.4426950408889634
_LN2_HI = 0.6931471803691238  # ln 2 = _LN2_HI + _LN2_LO (32-bit leading part)
_LN2_LO = 1.9082149292705877e-10


@numba.njit(cache=True, inline='always', error_model='numpy')
def atan2(y: float, x: float) -> float:
    """atan2(y, x) in [-pi, pi] (atan2(+-0, x) = +-0 or +-pi as libm)."""
    ax, ay = abs(x), abs(y)
    hi = max(ax, ay)
    lo = min(ax, ay)
    big = lo > _TAN_PI_8 * hi
    num = lo - hi if big else lo
    den = lo + hi if big else hi
    den = den if den > 0.0 else 1.0
    t = num / den
    z = t * t
    p = _A11
    p = p * z + _A10
    p = p * z + _A9
    p = p * z + _A8
    p = p * z + _A7
    p = p * z + _A6
    p = p * z + _A5
    p = p * z + _A4
    p = p * z + _A3
    p = p * z + _A2
    p = p * z + _A1
    p = p * z + _A0
    r = t + t * z * p
    r = r + _PI_4 if big else r
    r = _PI_2 - r if ay > ax else r
    r = _PI - r if math.copysign(1.0, x) < 0.0 else r
    return math.copysign(r, y)


@intrinsic
def fetch_add(typingctx, counter, value):  # noqa: ANN001, ANN202
    """Atomically add ``value`` to ``counter[0]`` (an int64 array); return the old value.

    The lane kernel's workers take their next individual from one shared counter with it.
    """
    sig = types.int64(counter, value)

    def codegen(context, builder, signature, args):  # noqa: ANN001, ANN202
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, signature.args[0], ary,
                                       [context.get_constant(types.intp, 0)])
        add = context.cast(builder, args[1], signature.args[1], types.int64)
        return builder.atomic_rmw('add', ptr, add, 'seq_cst')

    return sig, codegen


@intrinsic
def _bits_to_double(typingctx, bits):  # noqa: ANN001, ANN202
    """Reinterpret an int64 as a float64 (a plain LLVM bitcast, vectorizable)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):  # noqa: ANN001, ANN202
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


@numba.njit(cache=True, inline='always', error_model='numpy')
def exp(x: float) -> float:
    """e^x, clamped to [EXP_MIN, EXP_MAX] (far beyond where the stall sigmoid saturates)."""
    xc = min(max(x, EXP_MIN), EXP_MAX)
    n = math.floor(xc * _LOG2E + 0.5)
    r = (xc - n * _LN2_HI) - n * _LN2_LO
    p = 1.0 / 6227020800.0  # 1/13!
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    return p * _bits_to_double((np.int64(n) + 1023) << 52)  # type: ignore[call-arg]


_F = np.float32
_F_PI, _F_PI_2, _F_PI_4 = _F(math.pi), _F(0.5 * math.pi), _F(0.25 * math.pi)
_F_TAN_PI_8 = _F(_TAN_PI_8)
_F_ZERO, _F_ONE, _F_HALF = _F(0.0), _F(1.0), _F(0.5)
_FA0, _FA1, _FA2, _FA3 = (_F(-0.33332931995391846), _F(0.19977137446403503),
                          _F(-0.1387222558259964), _F(0.08037756383419037))
EXP_F32_LIMIT = 80.0
_F_EXP_MIN, _F_EXP_MAX = _F(-EXP_F32_LIMIT), _F(EXP_F32_LIMIT)
_F_LOG2E = _F(_LOG2E)
_F_LN2_HI = _F(0.693359375)  # 355 / 512, exact in float32; ln 2 = hi + lo
_F_LN2_LO = _F(math.log(2.0) - 0.693359375)
_F_INV_FACT = tuple(_F(1.0 / math.factorial(k)) for k in range(8))


@numba.njit(cache=True, inline='always', error_model='numpy')
def atan2_f32(y: np.float32, x: np.float32) -> np.float32:
    """float32 atan2(y, x) in [-pi, pi], as ``atan2`` with a shorter polynomial."""
    ax, ay = abs(x), abs(y)
    hi = max(ax, ay)
    lo = min(ax, ay)
    big = lo > _F_TAN_PI_8 * hi
    num = lo - hi if big else lo
    den = lo + hi if big else hi
    den = den if den > _F_ZERO else _F_ONE
    t = num / den
    z = t * t
    p = _FA3
    p = p * z + _FA2
    p = p * z + _FA1
    p = p * z + _FA0
    r = t + t * z * p
    r = r + _F_PI_4 if big else r
    r = _F_PI_2 - r if ay > ax else r
    r = _F_PI - r if x < _F_ZERO or (x == _F_ZERO and math.copysign(_F_ONE, x) < _F_ZERO) \
        else r
    return r if y > _F_ZERO or (y == _F_ZERO and math.copysign(_F_ONE, y) > _F_ZERO) else -r


@intrinsic
def _bits_to_float(typingctx, bits):  # noqa: ANN001, ANN202
    """Reinterpret an int32 as a float32 (a plain LLVM bitcast, vectorizable)."""
    sig = types.float32(types.int32)

    def codegen(context, builder, signature, args):  # noqa: ANN001, ANN202
        return builder.bitcast(args[0], ir.FloatType())

    return sig, codegen


@numba.njit(cache=True, inline='always', error_model='numpy')
def exp_f32(x: np.float32) -> np.float32:
    """float32 e^x, clamped to [-80, 80] (2^n stays a normal float32)."""
    xc = min(max(x, _F_EXP_MIN), _F_EXP_MAX)
    nf = np.floor(xc * _F_LOG2E + _F_HALF)
    r = (xc - nf * _F_LN2_HI) - nf * _F_LN2_LO
    c = _F_INV_FACT
    p = c[7]
    p = p * r + c[6]
    p = p * r + c[5]
    p = p * r + c[4]
    p = p * r + c[3]
    p = p * r + c[2]
    p = p * r + c[1]
    p = p * r + c[0]
    return p * _bits_to_float((np.int32(nf) + np.int32(127)) << np.int32(23))  # type: ignore[call-arg]


@numba.njit(cache=True, inline='always', error_model='numpy')
def sin_cos(x: float) -> tuple[float, float]:
    """(sin x, cos x) for |x| < 1e6."""
    k = math.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    s = 1.0 / 355687428096000.0  # 1/17!
    s = s * z - 1.0 / 1307674368000.0
    s = s * z + 1.0 / 6227020800.0
    s = s * z - 1.0 / 39916800.0
    s = s * z + 1.0 / 362880.0
    s = s * z - 1.0 / 5040.0
    s = s * z + 1.0 / 120.0
    s = s * z - 1.0 / 6.0
    s = r + r * z * s
    c = 1.0 / 20922789888000.0  # 1/16!
    c = c * z - 1.0 / 87178291200.0
    c = c * z + 1.0 / 479001600.0
    c = c * z - 1.0 / 3628800.0
    c = c * z + 1.0 / 40320.0
    c = c * z - 1.0 / 720.0
    c = c * z + 1.0 / 24.0
    c = c * z - 0.5
    c = 1.0 + z * c
    q = k - 4.0 * math.floor(0.25 * k)  # quadrant 0..3
    sn = c if q == 1.0 or q == 3.0 else s
    cs = s if q == 1.0 or q == 3.0 else c
    sn = -sn if q >= 2.0 else sn
    cs = -cs if q == 1.0 or q == 2.0 else cs
    return sn, cs
