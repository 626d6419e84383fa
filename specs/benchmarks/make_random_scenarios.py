"""Writes stlpy's two seeded scenarios as mission files, with stlpy's own draws.

stlpy's `RandomMultitarget(num_obstacles, num_groups, targets_per_group, T, seed)` and
`SteppingStones(num_stones, T, seed)` call ``np.random.seed(seed)`` and then draw corners
with ``np.random.uniform(0, 9)`` in the order reproduced below (obstacles 2 m, targets and
stones 1 m wide). Parameters are those of stlpy's examples: multitarget.py, 1 obstacle,
5 groups of 2, seed 0, x0 = (5, 2) and T = 25 as in stlpy's current example (at the
pySTL-era T = 15 no trajectory satisfies it: its MILP optimum is -0.005); stepping_stones.py,
15 stones, T = 20, seed 1, x0 = (2, 1.3). Run
``python specs/benchmarks/make_random_scenarios.py`` to rewrite them; tests/test_kinematic.py
checks that the shipped files equal this output.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _header(comment: list[str], name: str, samples: int, start: str) -> list[str]:
    """Comment, name, the stlpy double integrator, its clock and the start position."""
    return [*(f"# {line}" for line in comment), f"mission {name}",
            'vehicle "vehicles/double_integrator.toml"', f"horizon {samples - 1} s",
            "step 1 s", "extend hold", f"start position {start} m", ""]


def _box(name: str, x: float, y: float, size: float) -> str:
    return f"region {name} = box x [{x!r}, {x + size!r}] y [{y!r}, {y + size!r}] m"


def random_multitarget(num_obstacles: int = 1, num_groups: int = 5,
                       targets_per_group: int = 2, samples: int = 25, seed: int = 0) -> str:
    """The RandomMultitarget mission text."""
    np.random.seed(seed)
    obstacles = [(np.random.uniform(0, 9), np.random.uniform(0, 9))
                 for _ in range(num_obstacles)]
    groups = [[(np.random.uniform(0, 9), np.random.uniform(0, 9))
               for _ in range(targets_per_group)] for _ in range(num_groups)]
    lines = _header([
        "stlpy's RandomMultitarget benchmark (examples/multitarget.py), written by",
        "make_random_scenarios.py with stlpy's draws (np.random.seed(0)): visit one target of",
        "every group, avoid the obstacle. T = 25 samples at 1 s (stlpy's current example;",
        "at the pySTL-era T = 15 no trajectory satisfies it), windows clipped.",
    ], "stlpy_random_multitarget", samples, "(5, 2)")
    lines += [_box(f"obstacle_{i + 1}", x, y, 2.0) for i, (x, y) in enumerate(obstacles)]
    for g, group in enumerate(groups):
        lines += [_box(f"target_{g + 1}_{j + 1}", x, y, 1.0) for j, (x, y) in enumerate(group)]
    lines.append("")
    clear = " and ".join(f"position outside obstacle_{i + 1}" for i in range(num_obstacles))
    lines.append(f"clear := {clear}")
    reach = [" or ".join(f"position in target_{g + 1}_{j + 1}" for j in range(len(group)))
             for g, group in enumerate(groups)]
    terms = [f"always[0 s, {samples} s] clear"]
    terms += [f"eventually[0 s, {samples} s] ({r})" for r in reach]
    lines.append("spec := " + "\n    and ".join(terms))
    lines += ["critical := clear", "", "plan", "  minimize 0.01 * energy - robustness",
              "  robustness >= 0.05", ""]
    return "\n".join(lines)


def stepping_stones(num_stones: int = 15, samples: int = 20, seed: int = 1) -> str:
    """The SteppingStones mission text."""
    np.random.seed(seed)
    stones = [(np.random.uniform(0, 9), np.random.uniform(0, 9)) for _ in range(num_stones)]
    lines = _header([
        "stlpy's SteppingStones benchmark (examples/stepping_stones.py), written by",
        "make_random_scenarios.py with stlpy's draws (np.random.seed(1)): always stand on",
        "some stone, reach the last one. T = 20 samples at 1 s, windows clipped; no cost.",
    ], "stlpy_stepping_stones", samples, "(2, 1.3)")
    lines += [_box(f"stone_{i + 1}", x, y, 1.0) for i, (x, y) in enumerate(stones)]
    lines.append("")
    anywhere = "\n    or ".join(f"position in stone_{i + 1}" for i in range(num_stones))
    lines.append(f"on_a_stone := {anywhere}")
    lines.append(f"spec := always[0 s, {samples} s] on_a_stone\n"
                 f"    and eventually[0 s, {samples} s] (position in stone_{num_stones})")
    lines += ["", "plan", "  minimize -robustness", "  robustness >= 0.05", ""]
    return "\n".join(lines)


SCENARIOS = {"random_multitarget.stl": random_multitarget,
             "stepping_stones.stl": stepping_stones}


if __name__ == "__main__":
    for name, make in SCENARIOS.items():
        (HERE / name).write_text(make())
        print(f"wrote {HERE / name}")
