"""When the controller commands which model speed: ramp steps, their dwell, closed-loop timing.

ROS-free: the node asks ``SpeedPlan`` on every desired speed (``desire``) and every timer tick
(``tick``) and commands the speed it returns, if any. A ramp (see ``core/ramp.py``) goes to the
next step once the gait of the last one has flown ``ramp_dwell_s`` since its switch ended; while
a ramp is under way the closed loop waits. The closed loop (``SpeedLoop``) updates its PI once
per window of ``wingbeats`` wingbeats of the gait being flown, starting a whole window after the
last switch ended, and commands the corrected speed only when it differs from the model speed
by more than the deadband.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from flap_controller.core.closed_loop import SpeedPI, WingbeatAverager
from flap_controller.core.ramp import ramp_next

#: ``edge_toward(current_mps, target_mps)``: where a change leaves the current piece of a
#: piecewise gait model (None when the target is in the same piece), as the gait model answers.
EdgeToward = Callable[[float, float], 'float | None']

#: Two speeds closer than this are the same piece edge (the edge is then not flown first).
EDGE_TOLERANCE_MPS = 1e-6


@dataclass(frozen=True)
class SpeedCommand:
    """A model speed to command now, and why."""

    speed_mps: float
    from_mps: float
    #: A closed-loop correction's mean measured speed; None for a ramp step.
    measured_mps: float | None = None


class SpeedLoop:
    """Closed-loop timing around ``SpeedPI``: windows of whole wingbeats and a deadband."""

    def __init__(self, pi: SpeedPI, averager: WingbeatAverager, wingbeats: int,
                 deadband_mps: float) -> None:
        self.pi = pi
        self.averager = averager
        self.wingbeats = int(wingbeats)
        self.deadband_mps = float(deadband_mps)
        self.last_update_s: float | None = None

    def new_desired(self) -> None:
        """A new desired speed: forget the integral and the measurements."""
        self.pi.reset()
        self.averager.clear()

    def restart(self) -> None:
        """Simulation time went back (reset): start afresh, timing included."""
        self.new_desired()
        self.last_update_s = None

    def step(self, t_s: float, desired_mps: float, model_speed_mps: float,
             flying_since_s: float, period_s: float) -> SpeedCommand | None:
        """The correction due at ``t_s``, if any.

        Parameters
        ----------
        t_s
            Simulation time now.
        desired_mps
            The desired speed (clamped to the model's domain).
        model_speed_mps
            The speed the gait model flies now.
        flying_since_s
            When the gait being flown started (the end of the last switch).
        period_s
            Wingbeat period of the gait being flown.

        Returns
        -------
        SpeedCommand or None
            None until a window has passed since the switch and since the last update, without
            a full window of measurements, or when the PI output stays within the deadband.
        """
        window_s = self.wingbeats * period_s
        if t_s - flying_since_s < window_s:
            return None
        if self.last_update_s is not None and t_s - self.last_update_s < window_s:
            return None
        measured = self.averager.mean(t_s, window_s)
        if measured is None:
            return None
        self.last_update_s = t_s
        v_model = self.pi.update(desired_mps, measured, window_s)
        if abs(v_model - model_speed_mps) <= self.deadband_mps:
            return None
        return SpeedCommand(v_model, model_speed_mps, measured)


class SpeedPlan:
    """The model speed to command: the desired speed, through ramp steps and piece edges."""

    def __init__(self, model_speed_mps: float, edge_toward: EdgeToward, ramp_step_mps: float,
                 ramp_dwell_s: float, loop: SpeedLoop | None = None) -> None:
        self.model_speed_mps = float(model_speed_mps)
        self.edge_toward = edge_toward
        self.ramp_step_mps = float(ramp_step_mps)
        self.ramp_dwell_s = float(ramp_dwell_s)
        self.loop = loop
        self.desired_mps: float | None = None
        self.goal_mps: float | None = None  # a ramp's goal while its steps are under way

    def desire(self, speed_mps: float) -> float:
        """Take a new desired speed; return the first model speed to command toward it."""
        if self.desired_mps != speed_mps and self.loop is not None:
            self.loop.new_desired()
        self.desired_mps = speed_mps
        return self._toward(speed_mps)

    def advance(self) -> float:
        """The next step of a ramp under way, commanded now (for a caller that decides when,
        as the phugoid loop's stages do; ValueError when no ramp is under way)."""
        if self.goal_mps is None:
            raise ValueError('no ramp under way: nothing to advance')
        return self._toward(self.goal_mps)

    def restart(self) -> None:
        """Simulation time went back (reset): the closed loop starts afresh."""
        if self.loop is not None:
            self.loop.restart()

    def tick(self, t_s: float, flying_since_s: float | None, period_s: float
             ) -> SpeedCommand | None:
        """What to command at ``t_s``: a ramp's next step, a correction, or nothing.

        ``flying_since_s`` is when the gait being flown started, None while a switch is under
        way (nothing is commanded then); ``period_s`` is that gait's wingbeat period.
        """
        if flying_since_s is None:
            return None
        if self.goal_mps is not None:
            if t_s - flying_since_s < self.ramp_dwell_s:
                return None
            before = self.model_speed_mps
            return SpeedCommand(self._toward(self.goal_mps), before)
        if self.loop is None or self.desired_mps is None:
            return None
        correction = self.loop.step(t_s, self.desired_mps, self.model_speed_mps, flying_since_s,
                                    period_s)
        if correction is not None:
            self.model_speed_mps = correction.speed_mps
        return correction

    def _toward(self, goal_mps: float) -> float:
        """The next step toward ``goal_mps``: all of it, unless ramping or leaving a piece of
        a piecewise model (then that piece's edge first)."""
        step = ramp_next(self.model_speed_mps, goal_mps, self.ramp_step_mps)
        edge = self.edge_toward(self.model_speed_mps, step)
        if edge is not None and abs(edge - self.model_speed_mps) > EDGE_TOLERANCE_MPS:
            step = edge
        self.goal_mps = None if step == goal_mps else goal_mps
        self.model_speed_mps = step
        return step
