"""Parameters and services of the ``sim`` node (mixins of ``flap_sim.sim_node.SimNode``).

Parameters: one ROS parameter per ``SimConfig`` field, with its range and description; a change
is checked by ``SimConfig`` (refused naming the field and the range). Services: ``reset``,
``pause``, ``step`` (at most ``MAX_STEP_SERVICE_STEPS`` a request) and ``disturb``
(``flap_msgs/Disturb``: a gust step or a pitch-rate kick between two steps, see
``Simulator.disturb``; a value that is not finite or outside its range is refused naming the
field and the range, and nothing changes).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool

from flap_msgs.srv import Disturb, ResetSimulation, StepSimulation
from flap_sim.core.joint_command import TrajectoryLimits
from flap_sim.core.protocol import INITIAL_SPEED_RANGE_MPS, STATUS_INVALID
from flap_sim.core.sim_config import (
    DESCRIPTIONS,
    FIELD_NAMES,
    INTEGER_FIELDS,
    RANGES,
    READ_ONLY,
    SimConfig,
)

#: Most steps one ``step`` request may ask for. A request runs in one callback, so this bounds
#: how long the executor (flight, commands, services) is blocked: 1,000 steps with state
#: publishing took 0.15-0.2 s on a busy 2-core machine.
MAX_STEP_SERVICE_STEPS = 1_000


def _descriptor(name: str) -> ParameterDescriptor:
    desc = ParameterDescriptor(description=DESCRIPTIONS[name], read_only=name in READ_ONLY)
    if name in RANGES:
        lo, hi = RANGES[name]
        if name in INTEGER_FIELDS:
            desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(lo), to_value=float(hi), step=0.0)]
    return desc



class SimParameters:
    """The node's ROS parameters <-> ``SimConfig`` (a mixin of ``SimNode``, which provides
    the node, ``config``, ``buffer`` and the timing helpers)."""

    def _declare_parameters(self) -> SimConfig:
        """Declare one parameter per ``SimConfig`` field; build the config from them."""
        defaults = SimConfig()
        values: dict[str, Any] = {}
        for name in FIELD_NAMES:
            default = getattr(defaults, name)
            try:
                param = self.declare_parameter(name, default, _descriptor(name))
            except Exception as err:  # rclpy raises its own types for range/type errors
                raise ValueError(f'parameter {name}: {err}') from err
            values[name] = param.value
        return SimConfig(**values)

    @staticmethod
    def _limits(cfg: SimConfig) -> TrajectoryLimits:
        """The trajectory limits of a configuration."""
        return TrajectoryLimits(
            cfg.joint_lower_rad, cfg.joint_upper_rad, cfg.max_joint_rate_radps,
            cfg.max_joint_accel_radps2, cfg.max_command_age_s, cfg.max_command_horizon_s,
            cfg.max_trajectory_points)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Check a parameter change against ``SimConfig``; apply it or refuse it."""
        changes = {p.name: p.value for p in params if p.name in FIELD_NAMES}
        try:
            candidate = replace(self.config, **changes)
        except (ValueError, TypeError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        old = self.config
        self.config = candidate
        self.buffer.limits = self._limits(candidate)
        self.buffer.stop_time_s = candidate.stop_time_s
        self.buffer.blend_s = candidate.splice_blend_s
        if (candidate.mode, candidate.update_rate_hz) != (old.mode, old.update_rate_hz):
            self._make_timer()
        self._anchor()
        self._wake()
        return SetParametersResult(successful=True)


class SimServices:
    """The node's ``reset``, ``pause``, ``step`` and ``disturb`` services (a mixin of
    ``SimNode``: ``sim``, ``buffer``, ``advance``, ``publish``, ``_wake`` come from there)."""

    def reset_callback(self, request: ResetSimulation.Request, response: ResetSimulation.Response
                       ) -> ResetSimulation.Response:
        """Back to the initial condition at t = 0 (optionally another initial speed)."""
        speed = request.initial_speed if request.initial_speed != 0.0 else (
            self.config.initial_speed_mps)
        lo, hi = INITIAL_SPEED_RANGE_MPS
        if not (math.isfinite(speed) and lo <= speed <= hi):
            response.success = False
            response.message = (f'initial_speed={speed!r} outside the allowed range '
                                f'[{lo:g}, {hi:g}] m/s')
            return response
        self.sim.reset(float(speed))
        self.buffer.reset(0.0)
        self.invalid_reported = False
        self._anchor()
        self._wake()
        self.publish(force=True)
        response.success = True
        response.message = f'reset at {speed:g} m/s'
        return response

    def pause_callback(self, request: SetBool.Request, response: SetBool.Response
                       ) -> SetBool.Response:
        """Pause (true) or resume (false) the flight."""
        self.paused = bool(request.data)
        self._anchor()
        self._wake()
        response.success = True
        response.message = 'paused' if self.paused else 'running'
        return response

    def step_callback(self, request: StepSimulation.Request, response: StepSimulation.Response
                      ) -> StepSimulation.Response:
        """Advance a paused flight by ``steps`` steps."""
        if not self.paused:
            response.success, response.message = False, 'not paused: call pause first'
        elif request.steps > MAX_STEP_SERVICE_STEPS:
            response.success = False
            response.message = (f'steps={request.steps} outside the allowed range [0, '
                                f'{MAX_STEP_SERVICE_STEPS}]: step a longer stretch with several '
                                'requests or with pause_at_s')
        elif self.sim.status == STATUS_INVALID:
            response.success = False
            response.message = f'flight invalid ({self.sim.snapshot().reason}): call reset'
        else:
            done = self.advance(int(request.steps))
            response.success = done == request.steps
            response.message = f'{done} steps' + ('' if response.success else
                                                  f': {self.sim.snapshot().reason}')
        response.sim_time = self.sim.t_s
        return response

    def disturb_callback(self, request: Disturb.Request, response: Disturb.Response
                         ) -> Disturb.Response:
        """Apply a gust step and/or a pitch-rate kick now (refused: a message naming why)."""
        response.sim_time = self.sim.t_s
        try:
            self.sim.disturb(float(request.headwind_mps), float(request.updraft_mps),
                             float(request.pitch_rate_kick_radps))
        except ValueError as err:
            response.success, response.message = False, f'disturbance refused: {err}'
            self.get_logger().warn(response.message,
                                   throttle_duration_sec=self.config.warn_throttle_s)
            return response
        self.publish(force=True)
        response.success = True
        response.message = (f'applied at t={self.sim.t_s:.3f} s: headwind '
                            f'{request.headwind_mps:g} m/s, updraft {request.updraft_mps:g} '
                            f'm/s, pitch-rate kick {request.pitch_rate_kick_radps:g} rad/s')
        self.get_logger().info(response.message)
        return response
