"""`stlmission check` shows the plan block's options as the mission sets them."""

from stlmission.experiments.cli.main import main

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
