"""Message <-> core conversions of the optimizer (the one module that knows both sides)."""

from __future__ import annotations

import array
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from flap_msgs.msg import EvaluationProtocol as ProtocolMsg
from flap_msgs.msg import EvaluationResult as ResultMsg
from flap_msgs.msg import Generation
from flap_msgs.msg import WingKinematics as WingKinematicsMsg
from flap_sim.convert import KINEMATICS_FIELDS
from flap_sim.core.kinematics import GENE_NAMES
from flap_sim.core.protocol import (
    STATUS_INVALID,
    STATUS_NOT_LEVEL,
    STATUS_OK,
    STATUSES,
    EvaluationProtocol,
    EvaluationResult,
)

#: WingKinematics message field of each gene (same order as GENE_NAMES); the message's ninth
#: field, ``stamp``, is the controller's (when a reported gait is flown from), unused here.
MSG_FIELDS: tuple[str, ...] = KINEMATICS_FIELDS
assert len(MSG_FIELDS) == len(GENE_NAMES)
assert set(MSG_FIELDS) <= set(WingKinematicsMsg.get_fields_and_field_types())

_STATUS_FROM_MSG = {ResultMsg.STATUS_OK: STATUS_OK, ResultMsg.STATUS_NOT_LEVEL: STATUS_NOT_LEVEL,
                    ResultMsg.STATUS_INVALID: STATUS_INVALID}
assert set(_STATUS_FROM_MSG.values()) == set(STATUSES)

#: EvaluationResult message fields that must hold finite numbers.
RESULT_FLOATS: tuple[str, ...] = ('speed', 'power', 'net_power', 'altitude_change',
                                  'altitude_band', 'window', 'violation', 'sim_time',
                                  'wall_time')


class BadAnswer(ValueError):
    """A sim instance's answer that does not fit the goal it was sent (a failed instance)."""


def genes_to_msgs(genes: np.ndarray) -> list[WingKinematicsMsg]:
    """(N, 8) genes -> WingKinematics messages."""
    out = []
    for row in np.asarray(genes, dtype=np.float64).reshape(-1, 8):
        msg = WingKinematicsMsg()
        for name, value in zip(MSG_FIELDS, row, strict=False):
            setattr(msg, name, float(value))
        out.append(msg)
    return out


def protocol_to_msg(protocol: EvaluationProtocol) -> ProtocolMsg:
    """The protocol message; the guards are not in the message, so they must be the defaults."""
    default = EvaluationProtocol()
    for name in ('max_pitch_rad', 'min_airspeed_mps', 'max_airspeed_mps'):
        if getattr(protocol, name) != getattr(default, name):
            raise ValueError(f'protocol.{name} cannot be sent to a sim instance (the '
                             f'EvaluationProtocol message has no such field); use the default '
                             f'{getattr(default, name)!r} or --backend local')
    return ProtocolMsg(duration=float(protocol.duration_s), window=float(protocol.window_s),
                       dt=float(protocol.dt_s), initial_speed=float(protocol.initial_speed_mps),
                       altitude_band=float(protocol.altitude_band_m))


def result_from_msg(msg: ResultMsg, index: int = 0) -> EvaluationResult:
    """EvaluationResult message -> core result, checked: every float finite, a known status,
    ``violation`` >= 0 and zero exactly when the status is ok (as the engine guarantees).

    Raises ``BadAnswer`` naming the result ``index`` and the field otherwise.
    """
    for name in RESULT_FLOATS:
        value = getattr(msg, name)
        if not math.isfinite(value):
            raise BadAnswer(f'result {index}: {name} is {value!r}, not a finite number')
    if msg.status not in _STATUS_FROM_MSG:
        known = ', '.join(f'{k} ({v})' for k, v in _STATUS_FROM_MSG.items())
        raise BadAnswer(f'result {index}: status {msg.status} is not one of {known}')
    status = _STATUS_FROM_MSG[msg.status]
    if msg.violation < 0.0 or (msg.violation == 0.0) != (status == STATUS_OK):
        raise BadAnswer(f'result {index}: violation {msg.violation!r} with status {status!r} '
                        f'(must be 0 for ok, > 0 otherwise)')
    return EvaluationResult(
        speed_mps=float(msg.speed), power_w=float(msg.power), net_power_w=float(msg.net_power),
        altitude_change_m=float(msg.altitude_change), altitude_band_m=float(msg.altitude_band),
        window_s=float(msg.window), violation=float(msg.violation), status=status,
        reason=str(msg.reason), sim_time_s=float(msg.sim_time),
        wall_time_s=float(msg.wall_time))


def results_from_msgs(msgs: Sequence[ResultMsg], individuals: int) -> list[EvaluationResult]:
    """The checked results of a goal of ``individuals`` gaits (one per gait, in goal order).

    The result message carries no ids: the count and the order are what ties an answer to its
    goal. Raises ``BadAnswer`` (nothing is returned) if the count or any result is wrong.
    """
    if len(msgs) != individuals:
        raise BadAnswer(f'{len(msgs)} results for {individuals} individuals')
    return [result_from_msg(msg, j) for j, msg in enumerate(msgs)]


def generation_to_msg(record: dict[str, Any]) -> Generation:
    """A run loop generation record -> Generation message."""
    def f64(values: Any) -> array.array:
        return array.array('d', np.ascontiguousarray(values, dtype=np.float64).reshape(-1))

    return Generation(generation=int(record['generation']), experiment=str(record['experiment']),
                      run=int(record['run']), evaluations=int(record['evaluations']),
                      genes=f64(record['genes']), speed=f64(record['speed']),
                      power=f64(record['power']), violation=f64(record['violation']),
                      hypervolume=float(record['hypervolume']))
