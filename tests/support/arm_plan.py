"""A plan-shaped reference for an articulated mission (the tests' and the arm flight
benchmark's): the base holds the mission's start pose while the arm pitches down and back,
with rotor forces and joint torques from Pinocchio's RNEA, so it is consistent with the
tree."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pinocchio

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.vehicles.articulated import ArticulatedVehicle, tree_model
from stlmission.compiler.vehicles.multirotor import allocation_matrix
from stlmission.runtime.joint_reference import joint_columns
from stlmission.runtime.plant import rotation_from_euler
from stlmission.runtime.reference import trajectory_table


def swinging_arm_plan(mission: CompiledMission, shoulder: float = 0.9, elbow: float = -0.5
                      ) -> pd.DataFrame:
    """The trajectory table over the mission's horizon: the base at the mission's start
    position and attitude, at rest; the shoulder 0 -> ``shoulder`` -> 0 [rad] and the elbow
    0 -> ``elbow`` -> 0 (a sin^2 profile over the horizon)."""
    vehicle = mission.vehicle
    if not isinstance(vehicle, ArticulatedVehicle):
        raise TypeError(f"{mission.path}: the vehicle is not articulated")
    model = tree_model(vehicle)
    data = model.createData()
    t = mission.step * np.arange(mission.steps + 1)
    s = np.sin(np.pi * t / t[-1]) ** 2
    q = np.column_stack([shoulder * s, elbow * s])
    qd = np.gradient(q, t, axis=0)
    qdd = np.gradient(qd, t, axis=0)
    start = np.asarray(mission.start.position, dtype=float)
    eta = np.asarray(mission.start.rpy, dtype=float)
    quaternion = pinocchio.Quaternion(rotation_from_euler(eta)).coeffs()
    G = allocation_matrix(vehicle)  # type: ignore[arg-type]
    xi, tau = [], []
    for k in range(t.size):
        generalized = pinocchio.rnea(model, data, np.concatenate([start, quaternion, q[k]]),
                                     np.concatenate([np.zeros(6), qd[k]]),
                                     np.concatenate([np.zeros(6), qdd[k]]))
        xi.append(np.linalg.solve(G, generalized[:6]))
        tau.append(generalized[6:])
    forces = np.array(xi)
    states = np.zeros((t.size, 12 + vehicle.n_rotors))
    states[:, 0:3], states[:, 3:6], states[:, 12:] = start, eta, forces
    inputs = np.zeros_like(forces)
    inputs[:-1] = np.diff(forces, axis=0) / mission.step
    table = trajectory_table(t, states, inputs, vehicle.c_f)
    names = tuple(joint.name for joint in vehicle.joints)
    return table.assign(**dict(zip(joint_columns(names), np.hstack([q, qd, tau]).T,
                                   strict=True)))
