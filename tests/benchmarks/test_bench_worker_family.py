"""The random-worker benchmark's miss causes, from a flight's row."""

import pytest

from benchmarks.bench_worker_family import miss_cause


def _row(statuses, reasons, status="completed", collisions=0):
    return {"status": status, "collisions": collisions, "statuses": statuses,
            "reasons": reasons}


@pytest.mark.parametrize(("row", "cause"), [
    (_row([], [], status="diverged"), "diverged"),
    (_row(["adopted"], [""], collisions=2), "collision"),
    (_row([], []), "no_replan"),
    (_row(["adopted"], [""]), "adopted_flown_short"),
    (_row(["too late"], ["the solve took 9.71 s (cpu clock): ready at t = 18.71 s, after "
                         "the mission's last sample"]), "ready_after_the_end"),
    (_row(["too late"], ["the solve took 4.35 s (cpu clock) > t_c 0.4 s: adopted at t = 12.90 s "
                         "from the old plan's path, it verifies at 0.1992 < kappa 0.2"]),
     "late_blend_below_kappa"),
    (_row(["not verified"], ["...; the start and the flown prefix bound the robustness by "
                             "-0.6417 < kappa 0.2 in these poses"]), "unsatisfiable"),
    (_row(["not verified"], ["...; the start and the flown prefix bound the robustness by "
                             "0.0973 < kappa 0.2 in these poses"]), "bound_below_kappa"),
    (_row(["adopted", "not verified"], ["", "solver status Solve_Succeeded: the best "
                                            "verified robustness -0.3169 is below kappa"]),
     "not_verified"),
])
def test_a_miss_is_classified_by_its_last_replan(row, cause):
    assert miss_cause(row) == cause
