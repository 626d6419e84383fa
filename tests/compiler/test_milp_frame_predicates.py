"""The point-mass MILP plans the base: a predicate on a frame of the vehicle
(`tool.position in R`) is encoded as the same predicate on the point mass's position, so
the warm start of the tool handover is that of the CoM handover with the same regions."""

from __future__ import annotations

import numpy as np

from stlmission.compiler.language.frontend import compile_text
from stlmission.compiler.planning.milp import milp_point_mass_guess
from stlmission.compiler.vehicles.dynamics import initial_state
from tests.support.paths import VEHICLES

MISSION = (f'mission m\nvehicle "{VEHICLES / "tilted_hexarotor_tool.toml"}"\n'
           "horizon 4 s\nstep 0.5 s\nstart position (0, 0, 1) m\n"
           "region goal = box x [1, 2] y [-0.5, 0.5] z [0.5, 1.5] m\n"
           "region wall = box x [0.4, 0.6] y [-2, 0.2] z [0, 2] m\n")


def _guess(signal: str) -> np.ndarray:
    mission = compile_text(MISSION + f"spec := eventually[0 s, 4 s] ({signal} in goal) and "
                           f"always[0 s, 4 s] ({signal} outside wall)\n")
    guess = milp_point_mass_guess(mission, mission.vehicle,
                                  initial_state(mission, mission.vehicle), time_limit=5.0)
    assert guess.source == "point-mass MILP"
    return guess.states


def test_a_frame_predicate_warm_starts_as_the_base_predicate():
    np.testing.assert_array_equal(_guess("tool.position"), _guess("position"))
