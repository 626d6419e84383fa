"""`stlmission plan`'s warm start in a forked process (`experiments.cli.warm_start`).

The fork runs only from a single-threaded process, and pytest's may hold threads of
earlier tests (Dask's): the fork cases run in a fresh interpreter, as the command does.
"""

import subprocess
import sys
import threading

from stlmission.experiments.cli.warm_start import start_warm_start
from stlmission.mission import load_mission
from tests.support.paths import SPECS

COMPARE = f"""
import numpy as np
from stlmission.compiler.planning import milp
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.vehicles.dynamics import initial_state
from stlmission.experiments.cli.warm_start import start_warm_start
from stlmission.mission import load_mission

# approach above: the loose and the tight big-M give different paths
mission = load_mission({str(SPECS / "handover.stl")!r}, {{"approach": "above"}})
vehicle = mission.compiled.vehicle
x0 = initial_state(mission.compiled, vehicle)
# the default options, and the command line's options, reach the forked MILP
paths = []
for options, big_m in ((None, "loose"), (PlannerOptions(milp_big_m="tight"), "tight")):
    forked = start_warm_start(mission, options)()
    here = milp.coarse_milp_guess(mission.compiled, vehicle, x0, 4.0, big_m)
    assert forked is not None, "no warm start from the child"
    assert forked.source == here.source, (forked.source, here.source)
    # HiGHS is deterministic on the same model: the same trajectory
    np.testing.assert_allclose(forked.states, here.states, atol=1e-9)
    assert forked.milp_margin == here.milp_margin
    paths.append(forked.states)
assert not np.allclose(*paths)
print("same")
"""

BROKEN = f"""
from stlmission.compiler.planning import milp
from stlmission.experiments.cli.warm_start import start_warm_start
from stlmission.mission import load_mission

def broken(mission, options=None):
    raise RuntimeError("no MILP today")

milp.multirotor_warm_start = broken  # the fork copies the patched module
print(start_warm_start(load_mission({str(SPECS / "handover.stl")!r}))())
"""


def _run(script: str) -> str:
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_forked_warm_start_is_the_in_process_one():
    assert _run(COMPARE) == "same"


def test_a_failing_child_leaves_the_warm_start_to_the_planner():
    assert _run(BROKEN) == "None"


def test_a_threaded_process_does_not_fork():
    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    try:
        assert start_warm_start(load_mission(SPECS / "handover.stl"))() is None
    finally:
        release.set()
        other.join()


def test_kinematic_vehicles_compute_their_warm_start_in_process():
    mission = load_mission(SPECS / "benchmarks" / "reach_avoid.stl")
    assert start_warm_start(mission)() is None


LIGHT = f"""
import sys
from stlmission.mission import load_mission

load_mission({str(SPECS / "handover.stl")!r})
print(sorted(m for m in ("pandas", "scipy.optimize", "scipy.ndimage", "casadi", "cvxpy")
             if m in sys.modules))
"""


def test_reading_a_mission_of_boxes_loads_no_heavy_library():
    # `stlmission plan` forks its warm start once the mission is read: every library
    # loaded before that delays the MILP (scipy.optimize 0.4 s, scipy.ndimage 0.3 s,
    # pandas 0.3 s)
    assert _run(LIGHT) == "[]"
