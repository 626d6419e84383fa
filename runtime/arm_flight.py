"""What `simulate` builds differently for an articulated vehicle (a multirotor with an arm):
the rigid view of it that the monitor, the envelope and the disturbance checks use, the
articulated plant, its controller and stepper, and what the flight cannot do yet (the
sentences the summary records).

The base's reference is the plan's base columns, as for a rigid vehicle (p the root
link's origin); the arm's is the plan's joint columns (`JointReference`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from stlmission.compiler.vehicles.articulated import ArticulatedVehicle, locked_vehicle
from stlmission.compiler.vehicles.multirotor import Vehicle
from stlmission.runtime.arm_controller import ArmController
from stlmission.runtime.arm_stepper import ArmStepper
from stlmission.runtime.articulated_plant import ArticulatedPlant, from_articulated_state
from stlmission.runtime.config import RuntimeConfig
from stlmission.runtime.disturbances import Disturbances
from stlmission.runtime.envelope import Envelope
from stlmission.runtime.joint_reference import JointReference
from stlmission.runtime.reference import Reference

__all__ = ["ARM_BACKEND_NOTE", "ARM_RECOVERY_NOTE", "ArmFlight", "arm_flight", "arm_summary",
           "rigid_view"]

ARM_RECOVERY_NOTE = ("not available for articulated vehicles: the recovery problem models a "
                     "rigid multirotor, so the monitor reports its triggers (status "
                     "'monitor only') and the plan in force is flown on; a mission re-plan "
                     "when the worker moves switches the base's and the arm's references")
ARM_BACKEND_NOTE = ("python: the compiled flight step models a rigid multirotor; an "
                    "articulated vehicle flies Plant and controller period by period")


def rigid_view(vehicle: ArticulatedVehicle) -> Vehicle:
    """The rigid multirotor of the arm locked at rest (``vehicle.rest``): its total mass,
    inertia, rotor arms and force limits size the envelope and the disturbances' physical
    range, its c_f gives the rotor speeds."""
    if vehicle.rest is not None:
        return vehicle.rest
    return locked_vehicle(vehicle.source, dict(zip((joint.name for joint in vehicle.joints),
                                                   vehicle.rest_angles, strict=True)))


@dataclass(frozen=True)
class ArmFlight:
    """The articulated parts of one flight: ``plant``, ``controller`` and ``stepper`` for
    `flight_loop.FlightParts` (the arm's reference is the stepper's ``joints``, which an
    adopted mission re-plan switches)."""

    plant: ArticulatedPlant
    controller: ArmController
    stepper: ArmStepper


def arm_flight(vehicle: ArticulatedVehicle, plan: pd.DataFrame, base_start: np.ndarray,
               start_time: float, reference: Reference, disturbances: Disturbances,
               envelope: Envelope, config: RuntimeConfig) -> ArmFlight:
    """The plant (at the plan's first base state ``base_start``, rigid layout, and its first
    joint angles, at rest, at ``start_time`` [s]), controller and stepper of an articulated
    flight that follows ``reference`` (the base's) and the plan's joint columns.

    Raises:
        ValueError: The plan lacks the arm's columns or has a non-finite joint value.
    """
    names = tuple(joint.name for joint in vehicle.joints)
    joints = JointReference.from_table(plan, names)
    nj = vehicle.n_joints
    angles = joints.q[0]
    x0 = np.concatenate([base_start[:12], angles, np.zeros(nj), base_start[12:]])
    plant = ArticulatedPlant(vehicle, config.plant, from_articulated_state(x0, nj))
    plant.time = start_time
    # the base's feedback is scaled by the vehicle as the plan starts
    locked = locked_vehicle(vehicle.source, dict(zip(names, map(float, angles), strict=True)))
    controller = ArmController(vehicle, locked, config.controller, config.arm,
                               config.plant.rotor_time_constant)
    stepper = ArmStepper(plant, controller, reference, joints, disturbances, envelope, config)
    return ArmFlight(plant, controller, stepper)


def arm_summary(table: pd.DataFrame, joints: JointReference, skipped: tuple[str, ...]
                ) -> dict[str, float | str]:
    """The summary keys of an articulated flight: the largest and median joint tracking
    error [rad] over the flight table (every joint), what ran instead of the recovery
    (``recovery``), which backend flew it (``backend``) and the critical terms the monitor
    left out (``monitor_skips``, `arm_critical`)."""
    names = joints.joints
    if len(table):
        error = np.abs(np.column_stack([table[f"q_{n}"] - table[f"ref_q_{n}"] for n in names]))
        worst = error.max(axis=1)
        largest, median = float(worst.max()), float(np.median(worst))
    else:
        largest = median = float("nan")
    return {"joint_tracking_error_max": largest, "joint_tracking_error_median": median,
            "recovery": ARM_RECOVERY_NOTE, "backend": ARM_BACKEND_NOTE,
            "monitor_skips": ", ".join(skipped)}
