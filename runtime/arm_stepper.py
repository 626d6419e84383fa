"""The flight loop's `Stepper` of an articulated vehicle: `ArmController.command` and
`ArticulatedPlant.step` period by period, in Python (there is no compiled flight step of
the tree yet). It hands the loop the base's state in the rigid layout, so the monitor, the
envelope and the flight table's base columns are a rigid vehicle's, and keeps the arm's
rows (`arm_rows`) for the table's joint columns.
"""

from __future__ import annotations

import numpy as np

from stlmission.runtime.arm_controller import ArmController, motion_acceleration
from stlmission.runtime.articulated_plant import ArticulatedPlant
from stlmission.runtime.config import RuntimeConfig
from stlmission.runtime.disturbances import Disturbances
from stlmission.runtime.envelope import Envelope
from stlmission.runtime.joint_reference import JointReference, JointSamples
from stlmission.runtime.reference import Reference, ReferenceSamples

__all__ = ["ArmStepper"]


class ArmStepper:
    """Flies control periods of an articulated vehicle (see the module docstring).

    Args:
        plant, controller: The articulated plant and its controller.
        reference: The base's reference (the loop's; sampled a period ahead too, for the
            reference's accelerations).
        joints: The arm's reference (the plan's joint columns).
        disturbances, envelope, config: As the rigid `flight_loop.PythonStepper`'s.
    """

    def __init__(self, plant: ArticulatedPlant, controller: ArmController,
                 reference: Reference, joints: JointReference, disturbances: Disturbances,
                 envelope: Envelope, config: RuntimeConfig):
        self.plant, self.controller = plant, controller
        self.reference, self.joints = reference, joints
        self.feedforward = config.arm.feedforward
        self.disturbances, self.envelope = disturbances, envelope
        self.period = config.controller.period
        self.substeps = max(1, round(config.controller.period / config.plant.step))
        # per flown period: t [s], q [rad], q_dot [rad/s], applied joint torque [N m]
        self.arm_rows: list[np.ndarray] = []

    def advance(self, times: np.ndarray, samples: ReferenceSamples
                ) -> tuple[np.ndarray, np.ndarray]:
        """As `flight_loop.Stepper.advance`; the states are the base's (rigid layout)."""
        plant, disturbances = self.plant, self.disturbances
        n = plant.vehicle.n_rotors
        joints = self.joints.sample_many(times)
        accelerations = self._accelerations(times, samples, joints)
        states, forces = [], []
        for j, t in enumerate(times):
            x = plant.paper_state()
            q, qd = plant.joint_state()
            states.append(x)
            if j and self.envelope.violation(x) is not None:
                forces.append(np.zeros(3))
                break
            _, com_velocity = plant.center_of_mass()
            command = self.controller.command(x, q, qd, com_velocity, samples.states[j],
                                              samples.inputs[j], joints, j, accelerations[j],
                                              self.period, samples.force[j])
            plant.efficiency = disturbances.efficiency(t, n)
            for impulse in disturbances.impulses_in(t, t + self.period):
                plant.apply_impulse(np.array(impulse.impulse), np.array(impulse.angular))
            force, torque = disturbances.wrench(t, com_velocity)
            forces.append(force)
            plant.step(command, force if force.any() else None,
                       torque if torque.any() else None, steps=self.substeps)
            self.arm_rows.append(np.concatenate([[t], q, qd, plant.applied_torque]))
        return np.array(states), np.array(forces)

    def _accelerations(self, times: np.ndarray, samples: ReferenceSamples,
                       joints: JointSamples) -> np.ndarray:
        """The reference's generalized acceleration (M, nv) at each period, as ``[arm]
        feedforward`` says (`arm_controller`); zero where the reference rests."""
        controller = self.controller
        if self.feedforward == "inputs":
            return np.array([controller.input_acceleration(samples.states[j], joints, j)
                             for j in range(times.size)])
        ahead = self.reference.sample_many(times + self.period).states
        rates_ahead = self.joints.sample_many(times + self.period).qd
        out = np.array([motion_acceleration(samples.states[j], ahead[j], joints.qd[j],
                                            rates_ahead[j], self.period)
                        for j in range(times.size)])
        out[joints.resting] = 0.0
        return out
