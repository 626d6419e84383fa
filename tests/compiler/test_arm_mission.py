"""The mission that needs the arm (`specs/handover_arm.stl`): the articulated vehicle plans
it to a verified trajectory with its body above the head band and its tool in the
handover box below it; with the arm locked at rest the same mission stays below kappa,
by the hover bound (fast) and by planning it (slow)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

from stlmission.compiler.vehicles.files import load_vehicle_file
from stlmission.compiler.vehicles.multirotor import allocation_matrix
from stlmission.mission import load_mission
from tests.support.paths import VEHICLES

LOCKED = VEHICLES / "tilted_hexarotor_arm_locked.toml"
# the drop [m] of the tool below the CoM that the mission needs at kappa 0.2 (the mission
# file's comment): CoM z >= 1.5 + 0.2, tool z <= 1.4 - 0.2 in the operator frame, whose mean
# roll and pitch 0.07 rad tilt the box by at most 0.07 * 0.8 m over its shrunk footprint
NEEDED_DROP = (1.5 + 0.2) - (1.4 - 0.2) - 0.07 * 0.8


def _rotation(roll: float, pitch: float) -> np.ndarray:
    """R_y(pitch) R_x(roll): yaw does not change heights."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    return np.array([[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]])


def _holds_still(vehicle, rotation: np.ndarray) -> bool:
    """Whether rotor forces within the bounds hold the body still at that attitude (the
    body-frame wrench balances the weight, no torque about the CoM)."""
    weight = rotation.T @ np.array([0.0, 0.0, vehicle.mass * vehicle.gravity])
    result = linprog(np.zeros(len(vehicle.rotors)), A_eq=allocation_matrix(vehicle),
                     b_eq=np.concatenate([weight, np.zeros(3)]),
                     bounds=[(vehicle.force_min, vehicle.force_max)] * len(vehicle.rotors))
    return result.status == 0


def _tool(vehicle) -> np.ndarray:
    return np.array(vehicle.frames["tool"].offset)


def test_the_locked_arm_cannot_hang_the_tool_low_enough_in_any_still_attitude() -> None:
    vehicle = load_vehicle_file(LOCKED)
    angles = np.linspace(-0.5, 0.5, 41)
    still = [(roll, pitch) for roll in angles for pitch in angles
             if _holds_still(vehicle, _rotation(roll, pitch))]
    assert (0.0, 0.0) in still
    # the still attitudes lie inside the grid: none on its edge
    assert not any(max(abs(roll), abs(pitch)) >= 0.5 for roll, pitch in still)
    drop = max(-(_rotation(roll, pitch) @ _tool(vehicle))[2] for roll, pitch in still)
    assert 0.2 < drop < 0.3  # tilting helps the locked arm (0.11 m level), but not enough
    assert drop < NEEDED_DROP - 0.1


def test_the_arm_reaches_the_needed_drop_with_room(tmp_path: Path) -> None:
    (tmp_path / "tilted_hexarotor_arm.urdf").write_text(
        (VEHICLES / "tilted_hexarotor_arm.urdf").read_text())
    reach = tmp_path / "reach.toml"
    reach.write_text((VEHICLES / "tilted_hexarotor_arm.toml").read_text()
                     + "\n[lock]\nshoulder = 1.4\nelbow = 0.17\n")
    tool = _tool(load_vehicle_file(reach))
    assert -tool[2] == pytest.approx(0.72, abs=0.01)  # forearm vertical, CoM lowered too
    assert -tool[2] > NEEDED_DROP + 0.2


def _locked(specs: Path, folder: Path) -> Path:
    """specs/handover_arm.stl naming the vehicle with the arm locked at rest."""
    path = folder / "handover_arm_locked.stl"
    path.write_text(re.sub(r'^vehicle "[^"]+"', f'vehicle "{LOCKED}"',
                           (specs / "handover_arm.stl").read_text(), count=1, flags=re.M))
    return path


@pytest.mark.slow
def test_the_arm_handover_plans_to_a_verified_trajectory(specs: Path) -> None:
    mission = load_mission(specs / "handover_arm.stl")
    plan = mission.plan()

    assert plan.success, plan.message
    assert plan.robustness >= plan.kappa - 1e-6
    assert plan.robustness == pytest.approx(mission.robustness(plan.trajectory))
    # the joints commanded by acceleration move along parabolas: the NLP's 2 RK4 substeps
    # need no refinement of the default 4-substep re-simulation that verifies them
    assert plan.verified_substeps == 4
    table = plan.trajectory
    assert table["p_z"].min() >= 1.5 + plan.kappa - 1e-6  # the body above the head band
    # the arm pitched down to reach below it: at least 0.5 rad at the shoulder
    assert table["q_shoulder"].max() > 0.5
    # the torques that give the commanded accelerations are within the URDF's efforts
    assert np.all(np.abs(table["tau_shoulder"]) <= 4.0 + 1e-6)
    assert np.all(np.abs(table["tau_elbow"]) <= 2.0 + 1e-6)
    assert np.all(np.abs(table[["qdd_shoulder", "qdd_elbow"]].to_numpy()) <= 200.0 + 1e-6)
    # the mission leaves the heading free; its yaw-rate weight keeps the body from turning
    # at random (unweighted, it turns through about 20 rad): less than half a turn in all
    assert np.abs(np.diff(table["yaw"].to_numpy())).sum() < np.pi


@pytest.mark.slow
def test_with_the_arm_locked_the_mission_stays_below_kappa(specs: Path, tmp_path: Path) -> None:
    plan = load_mission(_locked(specs, tmp_path)).plan()
    assert plan.robustness < plan.kappa
