"""model.yaml: the file form of a gait model (``gait_model``), loaded and saved with checks.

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

A *piecewise* model (``flap analyze`` of a front with branches, or ``flap calibrate`` of
several models) holds ``pieces: [model, model, ...]`` instead of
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
from pathlib import Path
from typing import Any

import yaml

from flap_controller.core.gait_model import (
    MODEL_FORMAT,
    AnyGaitModel,
    GaitModel,
    ParameterModel,
    PiecewiseGaitModel,
    _as_float,
    default_unit,
)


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


#: PyYAML's safe loader in C where libyaml is there (a calibrated model, 18 kB, loads in 8
#: instead of 53 ms, in every controller node and every process that reads it): the same
#: data, and like ``safe_load`` it builds no Python object a file could name.
SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def load_gait_model(path: str | Path) -> AnyGaitModel:
    """Read a model.yaml; ``ValueError`` names the file and what is wrong with it."""
    path = Path(path)
    try:
        data = yaml.load(path.read_text(encoding='utf-8'), Loader=SAFE_LOADER)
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


def _plain_float(value: float) -> float | None:
    v = float(value)
    return v if math.isfinite(v) else None


def _unit_or_raise(name: str, where: str) -> str:
    try:
        return default_unit(name)
    except ValueError:
        raise ValueError(f'{where}: unknown gene {name!r}') from None
