"""``specs/sweeps/quick_two.toml``: the quick sweep on two approaches, two plans first."""

from __future__ import annotations

from stlmission.experiments.sweep.config import expand_cells, load_sweep_config
from tests.support.paths import ROOT


def test_quick_two_is_the_quick_sweep_on_two_plans() -> None:
    quick = expand_cells(load_sweep_config(ROOT / "specs" / "sweeps" / "quick.toml"))
    two = expand_cells(load_sweep_config(ROOT / "specs" / "sweeps" / "quick_two.toml"))
    assert [c.part for c in two[:2]] == ["plan", "plan"] and len(two) == 2 * len(quick)
    assert {c.params_dict["approach"] for c in two} == {"left", "front"}
    assert {(c.risk.samples, c.risk.levels) for c in two[:2]} == {
        (quick[0].risk.samples, quick[0].risk.levels)}
    assert [c.cell_id for c in quick] == [c.cell_id for c in two
                                          if c.params_dict["approach"] == "left"]
