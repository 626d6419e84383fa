"""The articulated side of a mission re-plan in flight (`flight_events.Track`): the flown,
current and predicted states in the planner's layout, joints included, and the switch of both
references, the base's and the arm's, to an adopted re-plan.

The prediction flies copies of the articulated plant and its controller period by period
(the flight's own `ArmStepper` over the copies, the flight's clock), with the controller's
external-force estimate at t_l held as the only disturbance, as the rigid look-ahead
(`flight_events.predict_path`) does.
"""

from __future__ import annotations

import copy

import numpy as np
import pandas as pd

from stlmission.runtime.arm_stepper import ArmStepper
from stlmission.runtime.config import RuntimeConfig
from stlmission.runtime.disturbances import Disturbances, Gust
from stlmission.runtime.flight_events import Flown
from stlmission.runtime.joint_reference import JointReference
from stlmission.runtime.reference import Trajectory

__all__ = ["ArmTrack"]


class ArmTrack:
    """`flight_events.Track` of the articulated flight flown by ``stepper``."""

    def __init__(self, stepper: ArmStepper, config: RuntimeConfig):
        self.stepper, self.config = stepper, config

    def flown_states(self, flown: Flown, times: np.ndarray) -> np.ndarray:
        """The base's flown rows and the arm's flown periods, both interpolated linearly."""
        base = flown.states_at(times)  # (p, eta, v, omega, xi)
        return np.hstack([base[:, :12], self._flown_joints(times), base[:, 12:]])

    def current_state(self) -> np.ndarray:
        return self.stepper.plant.articulated_state()

    def _flown_joints(self, times: np.ndarray) -> np.ndarray:
        """The arm's angles and rates (M, 2 n_j) at ``times`` [s] from the stepper's rows
        (one per flown period: t, q, q_dot, torque)."""
        rows = np.array(self.stepper.arm_rows)
        nj = self.stepper.plant.n_joints
        return np.column_stack([np.interp(times, rows[:, 0], column)
                                for column in rows[:, 1:1 + 2 * nj].T])

    def predicted_states(self, t_l: float, times: np.ndarray) -> np.ndarray:
        """The planner's states (M, nx) at ``times`` [s] (increasing, after t_l) of copies
        of the plant and controller flown from t_l; a target between two period starts
        takes the nearer."""
        flight, period = self.stepper, self.config.controller.period
        plant, controller = copy.deepcopy(flight.plant), copy.deepcopy(flight.controller)
        force = controller.force_estimate.copy()
        counts = [max(1, round((float(target) - t_l) / period)) for target in times]
        held = Disturbances() if not force.any() else Disturbances(gusts=[Gust(
            tuple(float(f) for f in force), t_l, (max(counts) + 1) * period)])
        shadow = ArmStepper(plant, controller, flight.reference, flight.joints, held,
                            flight.envelope, self.config)
        out, done = [], 0
        for count in counts:
            if count > done:
                periods = t_l + period * np.arange(done, count)
                shadow.advance(periods, flight.reference.sample_many(periods))
                done = count
            out.append(plant.articulated_state())
        return np.array(out)

    def switch(self, table: pd.DataFrame, t0: float) -> None:
        """From ``t0`` [s] on, the base follows the re-plan's base columns and the arm its
        joint columns."""
        stepper = self.stepper
        stepper.reference.switch_nominal(
            Trajectory.from_table(table, stepper.plant.vehicle.n_rotors), t0)
        stepper.joints = stepper.joints.switched(
            JointReference.from_table(table, stepper.joints.joints), t0)
