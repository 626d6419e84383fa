"""`stlmission check` shows the plan block's options as the mission sets them."""

import contextlib
import io
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlmission.experiments.cli.main import main
from tests.support.paths import SPECS

MISSION = """mission o
horizon 2 s
step 1 s
x := position.x >= 0 m
spec := always[0 s, 2 s] x
plan
  minimize 0 * energy - robustness
  option nlp_substeps = 3
  option compile = false
  option smooth_floor = decomposed
  option milp_time_limit = 2.5
"""


def test_check_prints_the_plan_options(tmp_path, capsys):
    path = tmp_path / "o.stl"
    path.write_text(MISSION)
    assert main(["check", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1] == ("plan options: nlp_substeps = 3, compile = false, "
                         "smooth_floor = decomposed, milp_time_limit = 2.5")


def test_check_without_options_prints_no_options_line(specs, capsys):
    assert main(["check", str(specs / "handover.stl")]) == 0
    assert "plan options" not in capsys.readouterr().out


# --- the vehicle is validated whenever the mission is loaded ------------------------------

HEX_AXIS = "axis = [0.0, -0.342020143326, 0.939692620786]"
HEX_ROTOR_1 = "[[rotor]]  # rotor 1"

# case -> (old text, new text) in specs/vehicles/tilted_hexarotor.toml, the key the error
# names and the sentence after it
BAD_VEHICLES = {
    "negative_mass": ("mass = 2.25", "mass = -2.25", "mass: must be positive, got -2.25"),
    "zero_inertia": ("inertia = [2.07e-2, 2.10e-2, 3.10e-2]", "inertia = [0, 0, 0]",
                     "inertia: must be positive definite"),
    "nan_mass": ("mass = 2.25", "mass = nan", "mass: expected a finite number, got nan"),
    "inf_force_coefficient": ("c_f = 11.5e-4", "c_f = inf",
                              "c_f: expected a finite number, got inf"),
    "missing_c_tau": ("c_tau = 2.38e-5", "", "c_tau: missing key"),
    "force_min_above_force_max": ("force_min = 0.29", "force_min = 12",
                                  "force_min, force_max: force_min (12.0 N) must be below"),
    "non_symmetric_inertia": ("inertia = [2.07e-2, 2.10e-2, 3.10e-2]",
                              "inertia = [[2.07e-2, 1e-3, 0], [0, 2.10e-2, 0], [0, 0, 3.1e-2]]",
                              "inertia: the inertia matrix must be symmetric"),
    "too_heavy_to_lift": ("mass = 2.25", "mass = 50",
                          "force_max: 6 rotors of at most 11.5 N cannot lift the weight"),
    "cannot_hover_in_bounds": ("force_min = 0.29", "force_min = 4.0",
                               "force_min, force_max: no rotor forces in [4.0, 11.5] N hold "
                               "level hover"),
    "rotors_pushing_down": (HEX_AXIS, "axis = [0.0, -0.342020143326, -0.939692620786]",
                            "force_min, force_max: no rotor forces"),
    "zero_axis": (HEX_AXIS, "axis = [0, 0, 0]", "rotor[0].axis: must be a unit vector"),
    "spin_zero": ("\nspin = -1", "\nspin = 0", "rotor[0].spin: expected +1 or -1, got 0"),
    "infinite_weight": ("gravity = 9.81", "gravity = 1e308",
                        "mass, gravity: the weight m g is not a finite force"),
    "unknown_key": ("c_tau =", "c_tua =", "c_tua: unknown key (did you mean 'c_tau'?)"),
}


def _mission_with_vehicle(tmp_path, specs, vehicle_text: str):
    (tmp_path / "vehicles").mkdir()
    vehicle = tmp_path / "vehicles" / "tilted_hexarotor.toml"
    vehicle.write_text(vehicle_text)
    mission = tmp_path / "handover.stl"
    mission.write_text((specs / "handover.stl").read_text())
    return mission, vehicle.resolve()


def _check_rejects(command: list[str], vehicle, expected: str, capsys) -> None:
    assert main(command) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert f"error: vehicle file: {vehicle}: {expected}" in captured.err.splitlines()[0]


@pytest.mark.parametrize("case", sorted(BAD_VEHICLES))
def test_check_rejects_a_vehicle_plan_would_reject_naming_the_key(case, tmp_path, specs,
                                                                  capsys):
    old, new, expected = BAD_VEHICLES[case]
    text = (specs / "vehicles" / "tilted_hexarotor.toml").read_text()
    assert old in text
    mission, vehicle = _mission_with_vehicle(tmp_path, specs, text.replace(old, new, 1))
    _check_rejects(["check", str(mission)], vehicle, expected, capsys)


def test_too_few_rotors_is_rejected_by_check_and_robustness(tmp_path, specs, capsys):
    text = (specs / "vehicles" / "tilted_hexarotor.toml").read_text()
    three = text[:text.index(HEX_ROTOR_1.replace("1", "3"))]
    mission, vehicle = _mission_with_vehicle(tmp_path, specs, three)
    expected = "rotor: the 3 rotor(s) control 3 of the 6 wrench directions"
    _check_rejects(["check", str(mission)], vehicle, expected, capsys)
    flight = specs / "examples" / "handover_trajectory.csv"
    _check_rejects(["robustness", str(mission), "--trajectory", str(flight)], vehicle,
                   expected, capsys)


def test_a_binary_vehicle_file_is_an_error_naming_it(tmp_path, specs, capsys):
    mission, vehicle = _mission_with_vehicle(tmp_path, specs, "")
    vehicle.write_bytes(b"\xff\xfe\x00mass")
    _check_rejects(["check", str(mission)], vehicle, "not a text (UTF-8) file", capsys)


KINEMATIC_BAD = {
    "string_bound": ("position_bounds = [0.0, 10.0]", 'position_bounds = ["0", "10"]',
                     "position_bounds: expected a list of numbers"),
    "nan_bound": ("velocity_bounds = [-1.0, 1.0]", "velocity_bounds = [nan, 1.0]",
                  "velocity_bounds: a bound is nan"),
    "inverted_bound": ("input_bounds = [-0.5, 0.5]", "input_bounds = [0.5, -0.5]",
                       "input_bounds: a lower bound exceeds its upper bound"),
    "inf_cost": ("input_cost = [0.1, 0.1]", "input_cost = [inf, 0.1]",
                 "input_cost: expected 2 numbers >= 0"),
    "dimension_float": ("dimension = 2", "dimension = 2.5",
                        "dimension: a double_integrator moves in 2 or 3 dimensions"),
}


@pytest.mark.parametrize("case", sorted(KINEMATIC_BAD))
def test_check_rejects_a_bad_kinematic_vehicle_naming_the_key(case, tmp_path, specs, capsys):
    old, new, expected = KINEMATIC_BAD[case]
    benchmarks = specs / "benchmarks"
    text = (benchmarks / "vehicles" / "double_integrator.toml").read_text()
    assert old in text
    (tmp_path / "vehicles").mkdir()
    vehicle = tmp_path / "vehicles" / "double_integrator.toml"
    vehicle.write_text(text.replace(old, new, 1))
    mission = tmp_path / "reach_avoid.stl"
    mission.write_text((benchmarks / "reach_avoid.stl").read_text())
    _check_rejects(["check", str(mission)], vehicle.resolve(), expected, capsys)


# --- fuzz: mutated vehicle files through `check` ------------------------------------------

NUMBER = re.compile(r"(?<![\w.])-?\d+(\.\d+)?(e-?\d+)?(?![\w.])")
HEX_TEXT = (SPECS / "vehicles" / "tilted_hexarotor.toml").read_text()
HEX_LINES = [line for line in HEX_TEXT.splitlines() if not line.lstrip().startswith("#")]
VALUES = st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e308", "1e-308", '"x"', "true",
                          "[]", "[1, 2]", "{}", "1e400", "3"]) | st.floats(
    -1e3, 1e3, allow_nan=False).map(repr)


@st.composite
def vehicle_text(draw) -> str:
    lines = list(HEX_LINES)
    for _ in range(draw(st.integers(1, 3))):
        index = draw(st.integers(0, len(lines) - 1))
        kind = draw(st.sampled_from(["number", "drop", "duplicate", "truncate"]))
        numbers = list(NUMBER.finditer(lines[index]))
        if kind == "number" and numbers:
            match = draw(st.sampled_from(numbers))
            line = lines[index]
            lines[index] = line[:match.start()] + draw(VALUES) + line[match.end():]
        elif kind == "drop":
            del lines[index]
        elif kind == "duplicate":
            lines.insert(index, lines[index])
        elif kind == "truncate":
            lines[index] = lines[index][:draw(st.integers(0, len(lines[index])))]
    return "\n".join(lines) + "\n"


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(vehicle_text())
def test_a_mutated_vehicle_file_is_a_clear_error_or_a_vehicle_that_hovers(text):
    from stlmission.compiler.vehicles.files import load_vehicle_file
    from stlmission.compiler.vehicles.multirotor import hover_forces

    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        (root / "vehicles").mkdir()
        vehicle = root / "vehicles" / "tilted_hexarotor.toml"
        vehicle.write_text(text)
        mission = root / "handover.stl"
        mission.write_text((SPECS / "handover.stl").read_text())
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(["check", str(mission)])
        assert "Traceback" not in err.getvalue()
        assert code in (0, 2), err.getvalue()
        if code == 2:
            assert err.getvalue().startswith(f"{mission}:7:1: error: vehicle file: "
                                             f"{vehicle.resolve()}: ")
            return
        loaded = load_vehicle_file(vehicle)
        forces = hover_forces(loaded)
        assert np.all(forces >= loaded.force_min - 1e-9)
        assert np.all(forces <= loaded.force_max + 1e-9)


def test_a_mission_with_many_errors_shows_the_first_twenty_and_counts_the_rest(tmp_path,
                                                                                capsys):
    names = "\n".join(f"p{i} := position.x >= nope{i}" for i in range(60))
    path = tmp_path / "many.stl"
    path.write_text(f"mission many\nhorizon 2 s\nstep 1 s\n{names}\n"
                    "spec := always[0 s, 2 s] p0\n")
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.splitlines()
    shown = [line for line in err if ": error: unknown name" in line]
    assert shown[0] == f"{path}:4:21: error: unknown name 'nope0'"
    assert shown[-1].startswith(f"{path}:23:22: error: unknown name 'nope19'")
    assert len(shown) == 20
    assert err[-1] == ("stlmission: 40 more errors not shown "
                       "(fix the first 20 and run again)")
