"""The language side of a vehicle's frames: `NAME.position`, `NAME.velocity` (and their
`.x .y .z`) resolve to typed signal references on the frame's offset, print back to the
same text, and are refused with a sentence where they do not fit (the golden fixtures
`tests/fixtures/bad/frame_*` pin the errors' positions)."""

from __future__ import annotations

import pytest

from stlmission.compiler import ir
from stlmission.compiler.language.errors import MissionError, UnitMismatchError
from stlmission.compiler.language.frontend import compile_file, compile_text
from stlmission.compiler.vehicles.multirotor import load_vehicle
from tests.support.paths import SPECS, VEHICLES

# the tool frame of specs/vehicles/tilted_hexarotor_tool.toml (its URDF's `tool` link)
TOOL = ir.BodyPoint("tool", load_vehicle(VEHICLES / "tilted_hexarotor_tool.toml")
                    .frames["tool"].offset)
HEADER = (f'mission m\nvehicle "{VEHICLES / "tilted_hexarotor_tool.toml"}"\n'
          "horizon 2 s\nstep 0.1 s\nregion goal = box x [0, 2] y [0, 2] z [0, 2] m\n")


def _spec(body: str) -> ir.Formula:
    return compile_text(HEADER + body).source.spec


def test_a_frame_position_in_a_region_reads_the_frames_offset():
    assert _spec("spec := tool.position in goal\n") == ir.InRegion(
        ir.SignalRef("position", frame=TOOL), "goal", name="spec")


def test_components_and_velocity_keep_the_frame():
    spec = _spec("spec := tool.position.z >= 1 m and tool.velocity.y <= 0.5 m/s\n")
    assert spec == ir.And((
        ir.Compare(ir.SignalRef("position", 2, frame=TOOL), ">=", ir.Const(1.0, spec.args[0]
                   .rhs.dimension)),
        ir.Compare(ir.SignalRef("velocity", 1, frame=TOOL), "<=", ir.Const(0.5, spec.args[1]
                   .rhs.dimension)),
    ))


def test_a_frame_signal_differs_from_the_centre_of_masss():
    assert _spec("spec := tool.position in goal\n") != _spec("spec := position in goal\n")


def test_a_frame_velocity_has_the_dimension_of_a_velocity():
    assert _spec("spec := norm(tool.velocity) <= 1 m/s\n") is not None
    with pytest.raises(UnitMismatchError):
        _spec("spec := tool.velocity.x >= 1 m\n")


def test_the_tool_handover_prints_back_to_itself():
    mission = compile_file(SPECS / "handover_tool.stl")
    assert "ho := tool.position in handover" in mission.text
    again = compile_text(mission.text, str(SPECS / "handover_tool.stl"))
    assert again.source == mission.source
    assert again.content_hash == mission.content_hash


def test_a_vehicle_frame_wins_over_a_definition_of_its_name():
    # `.position` of a definition means nothing, of the vehicle's frame its point
    assert _spec("tool := 1 m\nspec := tool.position in goal\n") == ir.InRegion(
        ir.SignalRef("position", frame=TOOL), "goal", name="spec")


def test_position_of_a_definition_is_refused_when_no_frame_has_its_name():
    with pytest.raises(MissionError, match=r"`\.position` needs a vector signal"):
        _spec("arm := 1 m\nspec := arm.position in goal\n")
