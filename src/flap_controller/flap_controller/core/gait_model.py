"""The speed -> wing-kinematics gait model from innovization: what the controller flies.

The dataclasses and their evaluation; ``gait_model_file`` reads and writes them as model.yaml
(the layout is described there). A model holds, for each of the 8 genes, a polynomial of
flight speed in ascending powers whose output is the gene in SI units; it is valid on
``speed_domain_mps`` (outside it the speed is clamped, and every output is clipped into the
design box). A calibrated model also holds the speeds its own gaits were measured to fly, and a
piecewise model one model per family of gaits.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER, GENE_IS_ANGLE, GENE_NAMES

#: Format tag of the model file; bump it when the layout changes.
MODEL_FORMAT = 'flap-gait-model/1'


def default_unit(name: str) -> str:
    """Return the SI unit of gene ``name`` (``rad``, ``s`` or ``1`` for phase fractions)."""
    if name not in GENE_NAMES:
        raise ValueError(f'unknown gene {name!r}; expected one of {", ".join(GENE_NAMES)}')
    index = GENE_NAMES.index(name)
    if GENE_IS_ANGLE[index]:
        return 'rad'
    return 's' if name == 'period_s' else '1'


@dataclass(frozen=True)
class ParameterModel:
    """One gene as a polynomial of speed, with the quality of its fit.

    Parameters
    ----------
    degree : int
        Polynomial degree (>= 0); ``len(coefficients) == degree + 1``.
    coefficients : tuple of float
        Ascending powers of speed in m/s; output in ``unit``.
    unit : str
        SI unit of the output (``rad``, ``s`` or ``1``).
    r2 : float
        Coefficient of determination on the fitted Pareto set (may be NaN when undefined).
    cv_rmse : float
        Cross-validated root-mean-square error in ``unit`` (may be NaN when undefined).
    """

    degree: int
    coefficients: tuple[float, ...]
    unit: str
    r2: float = math.nan
    cv_rmse: float = math.nan

    def __post_init__(self) -> None:
        """Check the degree, the coefficient count and that every coefficient is finite."""
        if isinstance(self.degree, bool) or not isinstance(self.degree, (int, np.integer)):
            raise ValueError(f'degree must be an integer, got {self.degree!r}')
        if self.degree < 0:
            raise ValueError(f'degree must be >= 0, got {self.degree}')
        coefficients = tuple(float(c) for c in self.coefficients)
        object.__setattr__(self, 'coefficients', coefficients)
        object.__setattr__(self, 'degree', int(self.degree))
        if len(coefficients) != self.degree + 1:
            raise ValueError(
                f'degree {self.degree} needs {self.degree + 1} coefficients, '
                f'got {len(coefficients)}')
        if not all(math.isfinite(c) for c in coefficients):
            raise ValueError(f'coefficients must be finite, got {list(coefficients)}')
        if not isinstance(self.unit, str) or not self.unit:
            raise ValueError(f'unit must be a non-empty string, got {self.unit!r}')

    def evaluate(self, speed_mps: float | np.ndarray) -> np.ndarray:
        """Evaluate the polynomial (no clamping, no clipping) at ``speed_mps``."""
        return np.polynomial.polynomial.polyval(
            np.asarray(speed_mps, dtype=np.float64), np.asarray(self.coefficients))


@dataclass(frozen=True)
class GaitModel:
    """Speed -> the 8 genes, valid on ``speed_domain_mps``.

    Parameters
    ----------
    speed_domain_mps : tuple of float
        ``(lo, hi)`` finite, ``0 <= lo <= hi``: the speeds the model was fitted on.
    parameters : mapping of str to ParameterModel
        One entry per name of ``GENE_NAMES`` (stored in that order).
    metadata : mapping
        Free-form provenance (fit method, sources); not used for evaluation.
    """

    speed_domain_mps: tuple[float, float]
    parameters: Mapping[str, ParameterModel]
    metadata: Mapping[str, Any] = field(default_factory=dict)
    #: ``(argument_mps increasing, speed_mps, valid)`` measured, or None (see the module doc)
    calibration: tuple[tuple[float, ...], tuple[float, ...], tuple[bool, ...]] | None = None

    def __post_init__(self) -> None:
        """Check the domain, the calibration, and that ``parameters`` names each gene once."""
        domain = tuple(self.speed_domain_mps)
        if len(domain) != 2:
            raise ValueError(f'speed_domain_mps must be [lo, hi], got {list(domain)}')
        lo, hi = (float(v) for v in domain)
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo < 0.0 or lo > hi:
            raise ValueError(
                f'speed_domain_mps must be finite with 0 <= lo <= hi, got [{lo}, {hi}]')
        object.__setattr__(self, 'speed_domain_mps', (lo, hi))
        missing = [n for n in GENE_NAMES if n not in self.parameters]
        if missing:
            raise ValueError(f'parameters missing gene(s): {", ".join(missing)}')
        extra = [n for n in self.parameters if n not in GENE_NAMES]
        if extra:
            raise ValueError(f'parameters has unknown gene(s): {", ".join(map(str, extra))}')
        for name in GENE_NAMES:
            if not isinstance(self.parameters[name], ParameterModel):
                raise ValueError(f'parameters[{name!r}] must be a ParameterModel')
        object.__setattr__(
            self, 'parameters', {name: self.parameters[name] for name in GENE_NAMES})
        object.__setattr__(self, 'metadata', dict(self.metadata))
        if self.calibration is not None:
            object.__setattr__(self, 'calibration', _checked_calibration(self.calibration,
                                                                         (lo, hi)))

    def argument(self, speed_mps: float) -> float:
        """The polynomials' argument for ``speed_mps`` (clamped): itself unless calibrated."""
        v, _ = self.clamp_speed(speed_mps)
        if self.calibration is None:
            return v
        argument, speed, valid = self.calibration
        best: float | None = None
        for i in self._brackets(v):
            s0, s1 = speed[i], speed[i + 1]
            a = argument[i] if s1 == s0 else (
                argument[i] + (v - s0) / (s1 - s0) * (argument[i + 1] - argument[i]))
            if best is None or abs(a - v) < abs(best - v):
                best = a
        if best is None:  # between stretches of valid flights: the nearest measured speed
            k = min((i for i in range(len(speed)) if valid[i]), key=lambda i: abs(speed[i] - v))
            best = argument[k]
        return float(best)

    def steady_gap(self, speed_mps: float) -> tuple[float, float] | None:
        """The measured speeds (slower, faster) of the calibration's steady flights either side
        of ``speed_mps`` (clamped) when no two adjacent steady flights bracket it: no gait of
        the model was measured to fly it steadily, and ``argument`` flies the nearest. None
        when uncalibrated or bracketed."""
        v, _ = self.clamp_speed(speed_mps)
        if self.calibration is None or self._brackets(v):
            return None
        _, speed, valid = self.calibration
        flown = [s for s, ok in zip(speed, valid, strict=True) if ok]
        below = [s for s in flown if s < v]
        above = [s for s in flown if s > v]
        if not below or not above:
            return None
        return max(below), min(above)

    def _brackets(self, v: float) -> list[int]:
        """Indices ``i`` of the calibration whose measurements ``i`` and ``i + 1`` are both
        valid and bracket the speed ``v`` (none when uncalibrated)."""
        if self.calibration is None:
            return []
        _, speed, valid = self.calibration
        return [i for i in range(len(speed) - 1) if valid[i] and valid[i + 1]
                and min(speed[i], speed[i + 1]) <= v <= max(speed[i], speed[i + 1])]

    def clamp_speed(self, speed_mps: float) -> tuple[float, bool]:
        """Clamp ``speed_mps`` into the domain; return ``(clamped, was_clamped)``.

        Raises
        ------
        ValueError
            If ``speed_mps`` is NaN.
        """
        v = float(speed_mps)
        if math.isnan(v):
            raise ValueError('speed_mps must not be NaN')
        lo, hi = self.speed_domain_mps
        clamped = min(max(v, lo), hi)
        return clamped, clamped != v

    def kinematics(self, speed_mps: float) -> np.ndarray:
        """Return the 8 genes (SI, ``GENE_NAMES`` order) for ``speed_mps``.

        The speed is clamped into ``speed_domain_mps`` (and mapped through the calibration, if
        any) and each gene clipped into the design box, so the result is always finite and
        flyable-by-construction.

        Raises
        ------
        ValueError
            If ``speed_mps`` is NaN.
        """
        v = self.argument(speed_mps)
        genes = np.array([float(self.parameters[n].evaluate(v)) for n in GENE_NAMES])
        genes = np.where(np.isfinite(genes), genes, 0.5 * (DESIGN_LOWER + DESIGN_UPPER))
        return np.clip(genes, DESIGN_LOWER, DESIGN_UPPER)

    @property
    def pieces(self) -> tuple[GaitModel, ...]:
        """A plain model is its own only piece (the interface of ``PiecewiseGaitModel``)."""
        return (self,)

    def edge_toward(self, current_mps: float, target_mps: float) -> float | None:
        """A plain model has no piece to leave: None (see ``PiecewiseGaitModel``)."""
        return None


@dataclass(frozen=True)
class PiecewiseGaitModel:
    """Several gait models, each flown on its own speed domain (see the module doc)."""

    pieces: tuple[GaitModel, ...]
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """At least two pieces, each a plain (possibly calibrated) GaitModel; sorted by domain."""
        pieces = tuple(self.pieces)
        if len(pieces) < 2 or not all(isinstance(p, GaitModel) for p in pieces):
            raise ValueError(f'pieces must be at least 2 gait models, got {len(pieces)}')
        object.__setattr__(self, 'pieces', tuple(sorted(pieces,
                                                        key=lambda p: p.speed_domain_mps)))
        object.__setattr__(self, 'metadata', dict(self.metadata))

    @property
    def speed_domain_mps(self) -> tuple[float, float]:
        """From the lowest piece's lower end to the highest piece's upper end."""
        return (min(p.speed_domain_mps[0] for p in self.pieces),
                max(p.speed_domain_mps[1] for p in self.pieces))

    def piece(self, speed_mps: float) -> GaitModel:
        """The piece that flies ``speed_mps`` (``ValueError`` if NaN)."""
        v = float(speed_mps)
        if math.isnan(v):
            raise ValueError('speed_mps must not be NaN')

        def rank(p: GaitModel) -> tuple[float, float]:
            lo, hi = p.speed_domain_mps
            return max(lo - v, 0.0, v - hi), -min(v - lo, hi - v)
        return min(self.pieces, key=rank)

    def clamp_speed(self, speed_mps: float) -> tuple[float, bool]:
        """Clamp into the flying piece's domain (a speed between pieces goes to the nearer)."""
        return self.piece(speed_mps).clamp_speed(speed_mps)

    def kinematics(self, speed_mps: float) -> np.ndarray:
        """The flying piece's 8 genes for ``speed_mps`` (see ``GaitModel.kinematics``)."""
        return self.piece(speed_mps).kinematics(speed_mps)

    def steady_gap(self, speed_mps: float) -> tuple[float, float] | None:
        """The flying piece's ``GaitModel.steady_gap``."""
        return self.piece(speed_mps).steady_gap(speed_mps)

    def edge_toward(self, current_mps: float, target_mps: float) -> float | None:
        """Where a change from ``current_mps`` to ``target_mps`` leaves the current piece: its
        domain's end facing the target, when another piece flies the target; else None."""
        here, there = self.piece(current_mps), self.piece(target_mps)
        if here is there:
            return None
        lo, hi = here.speed_domain_mps
        return hi if target_mps > current_mps else lo


#: What ``load_gait_model`` returns.
AnyGaitModel = GaitModel | PiecewiseGaitModel


def _checked_calibration(calibration: Any, domain: tuple[float, float]
                         ) -> tuple[tuple[float, ...], tuple[float, ...], tuple[bool, ...]]:
    """Validate ``(argument, speed, valid)``; the domain must be the valid speeds' range."""
    try:
        argument, speed, valid = calibration
    except (TypeError, ValueError):
        raise ValueError('calibration must be (argument_mps, speed_mps, valid)') from None
    argument = tuple(float(v) for v in argument)
    speed = tuple(float(v) for v in speed)
    valid = tuple(bool(v) for v in valid)
    if not len(argument) == len(speed) == len(valid) or sum(valid) < 2:
        raise ValueError('calibration needs argument_mps, speed_mps and valid of equal length '
                         f'with at least 2 valid points, got {len(argument)}, {len(speed)}, '
                         f'{len(valid)} ({sum(valid)} valid)')
    if not all(math.isfinite(v) for v in argument + speed) or any(
            b <= a for a, b in zip(argument, argument[1:], strict=False)):
        raise ValueError('calibration: argument_mps must be strictly increasing and every '
                         'number finite')
    flown = [s for s, ok in zip(speed, valid, strict=True) if ok]
    if (min(flown), max(flown)) != domain:
        raise ValueError(f"a calibrated model's speed_domain_mps must be the range of its valid "
                         f'speeds [{min(flown)}, {max(flown)}], got [{domain[0]}, {domain[1]}]')
    return argument, speed, valid


def _as_float(value: Any, where: str, allow_nan: bool = False) -> float:
    if value is None and allow_nan:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{where} must be a number, got {value!r}')
    v = float(value)
    if not math.isfinite(v) and not (allow_nan and math.isnan(v)):
        raise ValueError(f'{where} must be finite, got {value!r}')
    return v
