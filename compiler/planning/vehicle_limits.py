"""Which of a multirotor's limits a verified trajectory exceeds: the NLP bounds the rotor
forces, the tilt and an arm's angles, rates and torques at its own samples, but the plan
is the inputs RE-SIMULATED (`planner._verify`), whose states differ from the NLP's by the
integration error; where a bound is active that difference can cross it."""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np

from stlmission.compiler.planning.multirotor_trajectory import effort_limits, joint_torques

if TYPE_CHECKING:
    from stlmission.compiler.vehicles.articulated import ArticulatedVehicle
    from stlmission.compiler.vehicles.multirotor import Vehicle

# an excess is reported beyond this fraction of the limit's magnitude (the NLP's own
# tolerances and a converged re-simulation stay far below it)
LIMIT_TOLERANCE = 0.01


def limit_excess(vehicle: Vehicle | ArticulatedVehicle, states: np.ndarray,
                 inputs: np.ndarray, step: float, tilt_limit: float,
                 planned_from: int = 1) -> list[str]:
    """One phrase per limit that ``states`` (nx, N+1) with ``inputs`` (nu, N) exceed by
    more than `LIMIT_TOLERANCE` at a sample from ``planned_from`` on (before it: the start
    or a flown prefix, not planned), at its worst sample, e.g. ``"joint elbow angle
    1.52 rad > 1.5 rad at t = 3.4 s"``; ``step`` [s] is the sample time, ``tilt_limit``
    [rad] the planner option."""
    phrases = []
    for name, unit, first, values, lower, upper in _limited(vehicle, states, inputs,
                                                            tilt_limit):
        excess = np.maximum(values - upper, lower - values)  # (rows, samples)
        # column c is sample c + 1 (states) or step c (torques): from step planned_from - 1
        # on, the inputs are planned; from sample planned_from on, the states
        excess[:, : planned_from - 1] = -np.inf
        # relative, with a floor: against a bound of 0 rounding noise is no excess
        slack = np.maximum(LIMIT_TOLERANCE * np.maximum(np.abs(lower), np.abs(upper)), 1e-9)
        beyond = excess - slack
        if not (beyond > 0).any():
            continue
        row, k = np.unravel_index(np.argmax(beyond), beyond.shape)
        value, high = values[row, k], values[row, k] > upper[row, 0]
        bound = upper[row, 0] if high else lower[row, 0]
        phrases.append(f"{name(row)} {value:.4g} {unit} {'>' if high else '<'} {bound:.4g} "
                       f"{unit} at t = {(k + first) * step:.3g} s")
    return phrases


def _limited(vehicle: Vehicle | ArticulatedVehicle, states: np.ndarray, inputs: np.ndarray,
             tilt_limit: float) -> Iterator[tuple]:
    """(row -> name, unit, the first sample's index, values (rows, N), lower (rows, 1),
    upper (rows, 1)) of every limited quantity: the states at samples 1..N, the joint
    torques of steps 0..N-1."""
    layout = vehicle.layout
    planned = states[:, 1:]
    forces = planned[layout.rotor_forces]
    yield (lambda i: f"rotor {i + 1} force", "N", 1, forces,
           np.full((len(forces), 1), vehicle.force_min), np.full((len(forces), 1),
                                                                 vehicle.force_max))
    yield (lambda i: ("roll", "pitch")[i], "rad", 1, planned[3:5],
           np.full((2, 1), -tilt_limit), np.full((2, 1), tilt_limit))
    joints = getattr(vehicle, "joints", ())
    if not joints:
        return
    lower = np.array([[joint.lower] for joint in joints])
    upper = np.array([[joint.upper] for joint in joints])
    velocity = np.array([[joint.velocity] for joint in joints])
    effort = effort_limits(vehicle, 1)[1][:, None]
    yield (lambda j: f"joint {joints[j].name} angle", "rad", 1,
           planned[layout.joint_angles], lower, upper)
    yield (lambda j: f"joint {joints[j].name} rate", "rad/s", 1,
           planned[layout.joint_rates], -velocity, velocity)
    yield (lambda j: f"joint {joints[j].name} torque", "N m", 0,
           joint_torques(vehicle, states, inputs), -effort, effort)
