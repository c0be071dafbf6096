"""The speed -> wing-kinematics model from innovization (model.yaml): dataclasses, load and save.

A gait model holds, for each of the 8 genes, a polynomial of flight speed (m/s) in plain
ascending powers (``c0 + c1 v + c2 v**2 + ...``, as in the paper's Fig. 5) whose output is the
gene in SI units (radians, seconds, phase fractions). It is valid on ``speed_domain_mps``, the
speed range of the Pareto set it was fitted on: outside it the speed is clamped, and every output
is clipped into the design box, so a controller never commands an untested gait.

YAML layout (``format: flap-gait-model/1``)::

    format: flap-gait-model/1
    speed_domain_mps: [lo, hi]
    parameters:
      period_s: {degree: 2, coefficients: [c0, c1, c2], unit: s, r2: 0.93, cv_rmse: 0.01}
      ...          # every name of GENE_NAMES exactly once

Extra top-level keys (``source``, ``selection``...) are kept as ``metadata``.

A *calibrated* model (``flap calibrate``) also holds ``calibration: {argument_mps: [...],
speed_mps: [...], valid: [...]}``: the mean speed that the model's own gait at each argument
(increasing) flew in the simulator under the evaluation protocol, and whether that flight was
valid (no guard tripped). Its ``speed_domain_mps`` is then the range of the valid speeds, and
``kinematics(v)`` evaluates the polynomials at the argument measured to fly ``v``: linear
interpolation between two *adjacent* valid measurements that bracket ``v`` (never across a crash
or a skipped point), the bracket whose argument is nearest ``v`` itself when several do (the
fitted trend's own choice), else the valid measurement of nearest speed. A feed-forward inverse
of the regression's bias; the arguments stay inside the fitted domain.

A *piecewise* model (``flap combine``) holds ``pieces: [model, model, ...]`` instead of
``parameters``, each a complete model as above, and a top-level ``speed_domain_mps`` spanning
them all. A speed is flown by the piece whose domain holds it (the one it lies deepest inside
where domains overlap), else by the piece whose domain is nearest, at that domain's edge. It
exists because one polynomial per gene cannot follow a front whose gaits jump between families:
level flight below 10 m/s needs twice the dihedral amplitude and the shortest period, and a
single fit across both families gave gaits that fly neither (diving to 28.5 m/s, or 12 m altitude
bands, where each family's own fit keeps within about 3 m).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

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
        for i in range(len(argument) - 1):
            if not (valid[i] and valid[i + 1]):
                continue
            s0, s1 = speed[i], speed[i + 1]
            if not min(s0, s1) <= v <= max(s0, s1):
                continue
            a = argument[i] if s1 == s0 else (
                argument[i] + (v - s0) / (s1 - s0) * (argument[i + 1] - argument[i]))
            if best is None or abs(a - v) < abs(best - v):
                best = a
        if best is None:  # between stretches of valid flights: the nearest measured speed
            k = min((i for i in range(len(speed)) if valid[i]), key=lambda i: abs(speed[i] - v))
            best = argument[k]
        return float(best)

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


def model_to_dict(model: AnyGaitModel) -> dict[str, Any]:
    """Return the YAML-ready dictionary of ``model``."""
    if isinstance(model, PiecewiseGaitModel):
        pieces: dict[str, Any] = {
            'format': MODEL_FORMAT,
            'speed_domain_mps': [float(v) for v in model.speed_domain_mps],
            'pieces': [model_to_dict(p) for p in model.pieces]}
        pieces.update((k, v) for k, v in model.metadata.items() if k not in pieces)
        return pieces
    data: dict[str, Any] = {
        'format': MODEL_FORMAT,
        'speed_domain_mps': [float(v) for v in model.speed_domain_mps],
        'parameters': {},
    }
    for name, p in model.parameters.items():
        data['parameters'][name] = {
            'degree': p.degree,
            'coefficients': [float(c) for c in p.coefficients],
            'unit': p.unit,
            'r2': _plain_float(p.r2),
            'cv_rmse': _plain_float(p.cv_rmse),
        }
    if model.calibration is not None:
        argument, speed, valid = model.calibration
        data['calibration'] = {'argument_mps': list(argument), 'speed_mps': list(speed),
                               'valid': list(valid)}
    for key, value in model.metadata.items():
        if key not in data:
            data[key] = value
    return data


def model_from_dict(data: Any) -> AnyGaitModel:
    """Build a gait model from a parsed YAML mapping; ``ValueError`` names what is wrong."""
    if not isinstance(data, Mapping):
        raise ValueError('gait model must be a YAML mapping')
    tag = data.get('format')
    if tag != MODEL_FORMAT:
        raise ValueError(f'format must be {MODEL_FORMAT!r}, got {tag!r}')
    if 'pieces' in data:
        if not isinstance(data['pieces'], (list, tuple)):
            raise ValueError('pieces must be a list of gait models')
        pieces = []
        for i, entry in enumerate(data['pieces']):
            try:
                piece = model_from_dict(entry)
            except ValueError as err:
                raise ValueError(f'pieces[{i}]: {err}') from None
            if not isinstance(piece, GaitModel):
                raise ValueError(f'pieces[{i}]: a piece must not itself have pieces')
            pieces.append(piece)
        return PiecewiseGaitModel(tuple(pieces), {
            k: v for k, v in data.items() if k not in ('format', 'speed_domain_mps', 'pieces')})
    domain = data.get('speed_domain_mps')
    if not isinstance(domain, (list, tuple)) or len(domain) != 2:
        raise ValueError(f'speed_domain_mps must be a list [lo, hi], got {domain!r}')
    domain_f = tuple(_as_float(v, 'speed_domain_mps') for v in domain)
    params = data.get('parameters')
    if not isinstance(params, Mapping):
        raise ValueError('parameters must be a mapping from gene name to its polynomial')
    models: dict[str, ParameterModel] = {}
    for name, entry in params.items():
        where = f'parameters.{name}'
        if not isinstance(entry, Mapping):
            raise ValueError(f'{where} must be a mapping')
        for key in ('degree', 'coefficients'):
            if key not in entry:
                raise ValueError(f'{where}.{key} is missing')
        coefficients = entry['coefficients']
        if not isinstance(coefficients, (list, tuple)):
            raise ValueError(f'{where}.coefficients must be a list')
        degree = entry['degree']
        if isinstance(degree, bool) or not isinstance(degree, int):
            raise ValueError(f'{where}.degree must be an integer, got {degree!r}')
        try:
            models[str(name)] = ParameterModel(
                degree=degree,
                coefficients=tuple(
                    _as_float(c, f'{where}.coefficients') for c in coefficients),
                unit=str(entry.get('unit') or _unit_or_raise(str(name), where)),
                r2=_as_float(entry.get('r2', math.nan), f'{where}.r2', allow_nan=True),
                cv_rmse=_as_float(
                    entry.get('cv_rmse', math.nan), f'{where}.cv_rmse', allow_nan=True),
            )
        except ValueError as err:
            raise ValueError(f'{where}: {err}') from None
    calibration = None
    if data.get('calibration') is not None:
        cal = data['calibration']
        keys = ('argument_mps', 'speed_mps', 'valid')
        if not isinstance(cal, Mapping) or not all(isinstance(cal.get(k), (list, tuple))
                                                   for k in keys):
            raise ValueError('calibration must be a mapping with lists argument_mps, speed_mps '
                             'and valid')
        if not all(isinstance(v, bool) for v in cal['valid']):
            raise ValueError('calibration.valid must be a list of booleans')
        calibration = (tuple(_as_float(v, 'calibration.argument_mps')
                             for v in cal['argument_mps']),
                       tuple(_as_float(v, 'calibration.speed_mps') for v in cal['speed_mps']),
                       tuple(cal['valid']))
    metadata = {k: v for k, v in data.items()
                if k not in ('format', 'speed_domain_mps', 'parameters', 'calibration')}
    return GaitModel(speed_domain_mps=(domain_f[0], domain_f[1]), parameters=models,
                     metadata=metadata, calibration=calibration)  # type: ignore[arg-type]


def load_gait_model(path: str | Path) -> AnyGaitModel:
    """Read a model.yaml; ``ValueError`` names the file and what is wrong with it."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as err:
        raise ValueError(f'{path}: cannot read gait model: {err}') from None
    except yaml.YAMLError as err:
        raise ValueError(f'{path}: not valid YAML: {err}') from None
    try:
        return model_from_dict(data)
    except ValueError as err:
        raise ValueError(f'{path}: {err}') from None


def save_gait_model(model: AnyGaitModel, path: str | Path) -> None:
    """Write ``model`` to ``path`` as YAML (coefficients at full double precision)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(model_to_dict(model), sort_keys=False, default_flow_style=None)
    path.write_text(text, encoding='utf-8')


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


def _plain_float(value: float) -> float | None:
    v = float(value)
    return v if math.isfinite(v) else None


def _unit_or_raise(name: str, where: str) -> str:
    try:
        return default_unit(name)
    except ValueError:
        raise ValueError(f'{where}: unknown gene {name!r}') from None


def _as_float(value: Any, where: str, allow_nan: bool = False) -> float:
    if value is None and allow_nan:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{where} must be a number, got {value!r}')
    v = float(value)
    if not math.isfinite(v) and not (allow_nan and math.isnan(v)):
        raise ValueError(f'{where} must be finite, got {value!r}')
    return v
