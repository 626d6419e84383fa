"""The disturbances of a flight at its control periods, as arrays: what the compiled flight
step (`flight_step`) takes per period. The same numbers `Disturbances.wrench`,
`efficiency` and `impulses_in` give period by period, computed for many periods at once
(the wind's drag is split into its state-free part, sum_w d_w a_w(t), and the drag
coefficient, so the step applies it to the measured velocity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stlmission.runtime.disturbances import Disturbances

__all__ = ["PeriodDisturbances", "period_disturbances"]


@dataclass(frozen=True)
class PeriodDisturbances:
    """Per control period (M rows): gust force [N, world] (M, 3) and torque [N m, body]
    (M, 3), wind push sum_w d_w a_w(t) [N, world] (M, 3) and drag sum_w d_w [N s/m] (M,),
    rotor efficiencies (M, N_p), impulses [N s, world] (M, 3) and angular impulses
    [N m s, body] (M, 3) applied at the period's start."""

    gust_force: np.ndarray
    gust_torque: np.ndarray
    wind_push: np.ndarray
    wind_drag: np.ndarray
    efficiency: np.ndarray
    impulse: np.ndarray
    angular_impulse: np.ndarray

    def force(self, velocity: np.ndarray) -> np.ndarray:
        """The external force [N, world] (M, 3) on a vehicle at ``velocity`` (M, 3) [m/s]."""
        return self.gust_force + self.wind_push - self.wind_drag[:, None] * velocity


def period_disturbances(disturbances: Disturbances, times: np.ndarray, period: float,
                        n_rotors: int) -> PeriodDisturbances:
    """The disturbances at the control periods starting at ``times`` [s] (M,), each
    ``period`` [s] long (an impulse at time T belongs to every period with
    t <= T < t + period, as `Disturbances.impulses_in` says)."""
    t = np.asarray(times, dtype=float)
    count = t.size
    gust_force, gust_torque = np.zeros((count, 3)), np.zeros((count, 3))
    for gust in disturbances.gusts:
        s = (t - gust.start) / gust.duration
        on = (s >= 0.0) & (s < 1.0)
        factor = (np.where(on, 1.0, 0.0) if gust.shape == "step" else
                  np.where(on, 0.5 * (1.0 - np.cos(2.0 * math.pi * s)), 0.0))
        gust_force += factor[:, None] * np.array(gust.force)
        gust_torque += factor[:, None] * np.array(gust.torque)
    push, drag = np.zeros((count, 3)), np.zeros(count)
    for wind in disturbances.winds:
        on = (wind.start <= t) & (t < wind.start + wind.duration)
        air = np.array(wind.velocity) + np.array(wind.amplitude) * np.sin(
            2.0 * math.pi * wind.frequency * t + wind.phase)[:, None]
        push += np.where(on[:, None], wind.drag * air, 0.0)
        drag += np.where(on, wind.drag, 0.0)
    efficiency = np.ones((count, n_rotors))
    for loss in disturbances.rotor_losses:
        if loss.ramp <= 0.0:
            factor = np.where(t < loss.start, 1.0, loss.efficiency)
        else:
            with np.errstate(over="ignore"):  # a ramp of 1e-300 s: used only inside it
                ramp = 1.0 + (loss.efficiency - 1.0) * (t - loss.start) / loss.ramp
            factor = np.where(t < loss.start, 1.0,
                              np.where(t >= loss.start + loss.ramp, loss.efficiency, ramp))
        efficiency[:, loss.rotor - 1] *= factor
    impulse, angular = np.zeros((count, 3)), np.zeros((count, 3))
    for kick in disturbances.impulses:
        inside = (t <= kick.time) & (kick.time < t + period)
        impulse[inside] += np.array(kick.impulse)
        angular[inside] += np.array(kick.angular)
    return PeriodDisturbances(gust_force, gust_torque, push, drag, efficiency, impulse,
                              angular)
