"""Joint signals of an articulated vehicle in the language: ``joint.NAME`` [rad],
``joint.NAME.rate`` [rad/s], ``joint.NAME.torque`` [N m], typed, unparsed, evaluated on
the trajectory table's q_/qd_/tau_ columns and in CasADi; clear errors for a joint the
vehicle lacks, at its name."""

from __future__ import annotations

from pathlib import Path

import casadi
import numpy as np
import pandas as pd
import pytest

from stlmission.compiler.language.errors import MissionError, UnitMismatchError
from stlmission.compiler.language.frontend import compile_text
from stlmission.compiler.semantics.casadi_margins import signal_matrix, state_signals
from stlmission.compiler.semantics.trajectory import mission_robustness
from stlmission.experiments.cli.main import main
from tests.support.paths import SPECS

HEAD = f'''mission joints
vehicle "{SPECS / "vehicles" / "tilted_hexarotor_arm.toml"}"
horizon 0.2 s
step 0.1 s
'''


def _table(q: list[float], qd: list[float], tau: list[float]) -> pd.DataFrame:
    """A 3-sample table with only what the joint signals read."""
    return pd.DataFrame({"t": [0.0, 0.1, 0.2], "q_shoulder": q, "qd_shoulder": qd,
                         "tau_shoulder": tau, "q_elbow": [0.0] * 3, "qd_elbow": [0.0] * 3,
                         "tau_elbow": [0.0] * 3})


def _robustness(spec: str, table: pd.DataFrame, file: str = "<mission>") -> float:
    return float(mission_robustness(compile_text(HEAD + spec, file), table))


def test_the_joint_angle_rate_and_torque_are_signals_with_units() -> None:
    table = _table([0.1, 0.5, 0.3], [1.0, -2.0, 0.5], [0.2, -0.9, 0.0])
    # eventually the shoulder is at >= 0.4 rad: best margin 0.5 - 0.4 = 0.1
    assert _robustness("spec := eventually[0 s, 0.2 s] joint.shoulder >= 0.4 rad\n",
                       table) == pytest.approx(0.1)
    # always |rate| <= 3 rad/s: worst 3 - 2 = 1
    assert _robustness("spec := always[0 s, 0.2 s] abs(joint.shoulder.rate) <= 3 rad/s\n",
                       table) == pytest.approx(1.0)
    # always torque >= -1 N*m: worst -0.9 + 1 = 0.1
    assert _robustness("spec := always[0 s, 0.2 s] joint.shoulder.torque >= -1 N*m\n",
                       table) == pytest.approx(0.1)


def test_a_joint_signal_compares_only_with_its_unit() -> None:
    with pytest.raises(UnitMismatchError):
        compile_text(HEAD + "spec := joint.shoulder >= 0.4 m\n")
    with pytest.raises(UnitMismatchError):
        compile_text(HEAD + "spec := joint.elbow.torque <= 1 N\n")


@pytest.mark.parametrize(("spec", "column", "message"), [
    ("joint.wrist >= 0 rad", 15,
     "the vehicle 'tilted_hexarotor_arm' has no joint 'wrist'; its joints are: shoulder, "
     "elbow"),
    ("joint.elbow.speed >= 0 rad/s", 9,
     "a joint has the signals `joint.elbow` (angle), `joint.elbow.rate` and "
     "`joint.elbow.torque`, not `.speed`"),
])
def test_an_unknown_joint_or_attribute_is_an_error_at_it(spec: str, column: int,
                                                          message: str) -> None:
    with pytest.raises(MissionError) as error:
        compile_text(HEAD + f"spec := {spec}\n", "arm.stl")
    assert str(error.value).startswith(f"arm.stl:5:{column}: error: {message}")


def test_a_rigid_vehicle_has_no_joints() -> None:
    text = HEAD.replace("tilted_hexarotor_arm.toml", "tilted_hexarotor.toml")
    with pytest.raises(MissionError, match=r"arm.stl:5:15: error: the vehicle "
                       r"'tilted_hexarotor' has no joint 'shoulder'; it has no moving joints"):
        compile_text(text + "spec := joint.shoulder >= 0 rad\n", "arm.stl")


def test_the_cli_reports_an_unknown_joint_with_a_caret_and_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "arm.stl"
    path.write_text(HEAD + "spec := joint.wrist >= 0 rad\n")
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:5:15: error: the vehicle 'tilted_hexarotor_arm' has no joint 'wrist'" in err
    # the caret under `wrist`
    assert "\n    spec := joint.wrist >= 0 rad\n" + " " * 18 + "^~~~~\n" in err
    assert "Traceback" not in err


def test_a_mission_with_joint_signals_unparses_to_itself() -> None:
    mission = compile_text(HEAD + "spec := always[0 s, 0.2 s] (joint.shoulder >= 0.1 rad and "
                           "joint.elbow.rate <= 2 rad/s and joint.elbow.torque <= 1.5 N*m)\n")
    again = compile_text(mission.text.replace('vehicle "', 'vehicle "', 1))
    assert again.formula == mission.formula


def test_the_casadi_joint_signals_read_the_layout() -> None:
    mission = compile_text(HEAD + "spec := joint.shoulder >= 0 rad\n")
    layout = mission.vehicle.layout
    states = np.arange(layout.state_size * 2, dtype=float).reshape(layout.state_size, 2)
    torques = np.array([[7.0], [8.0]])
    signals = state_signals(signal_matrix(casadi.DM(states), casadi.DM(torques)),
                            layout.n_rotors, mission.vehicle.c_f, layout)
    np.testing.assert_array_equal(np.array(signals["joint.elbow"]), states[[13]])
    np.testing.assert_array_equal(np.array(signals["joint.shoulder.rate"]), states[[14]])
    np.testing.assert_array_equal(np.array(signals["joint.elbow.torque"]), [[8.0, 0.0]])
    np.testing.assert_array_equal(np.array(signals["rotor_force"]), states[16:22])
    # without the torques under the states there are none
    assert "joint.elbow.torque" not in state_signals(casadi.DM(states), layout.n_rotors,
                                                     mission.vehicle.c_f, layout)
