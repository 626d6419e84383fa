"""Benchmark: a URDF vehicle plans as fast as the TOML vehicle of the same rigid body.

The handover mission is planned with ``specs/vehicles/tilted_hexarotor_tool.toml`` (rigid
body from the URDF) and with a TOML-only vehicle file written from it (the same mass,
inertia, rotors and tool frame as numbers), interleaved in the same run: in process
(mission load, and plan after one warm-up plan each) and as the whole `stlmission plan`
command. Ratios URDF / TOML of the medians are the figures (target <= 1.1).
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.compiler.vehicles.multirotor import Vehicle, load_vehicle
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "urdf.json"
URDF_VEHICLE = ROOT / "specs" / "vehicles" / "tilted_hexarotor_tool.toml"
KAPPA_TOLERANCE = 1e-6  # IPOPT's tolerance on the verified robustness


def toml_text(vehicle: Vehicle) -> str:
    """A TOML-only vehicle file with ``vehicle``'s numbers (repr keeps every float exact)."""
    lines = [f'name = "{vehicle.name}"', 'kind = "multirotor"',
             f"mass = {vehicle.mass!r}",
             f"inertia = {[list(row) for row in vehicle.inertia]!r}",
             f"gravity = {vehicle.gravity!r}", f"force_min = {vehicle.force_min!r}",
             f"force_max = {vehicle.force_max!r}", f"c_f = {vehicle.c_f!r}",
             f"c_tau = {vehicle.c_tau!r}"]
    for rotor in vehicle.rotors:
        lines += ["[[rotor]]", f"position = {list(rotor.position)!r}",
                  f"axis = {list(rotor.axis)!r}", f"spin = {rotor.spin}"]
    for frame in vehicle.frames.values():
        lines += ["[[frame]]", f'name = "{frame.name}"', f"offset = {list(frame.offset)!r}"]
    return "\n".join(lines) + "\n"


def missions(folder: Path) -> dict[str, Path]:
    """The handover mission naming each vehicle, written into ``folder``."""
    from_urdf = load_vehicle(URDF_VEHICLE)
    toml_vehicle = folder / "tilted_hexarotor_tool_as_toml.toml"
    toml_vehicle.write_text(toml_text(from_urdf))
    text = (ROOT / "specs" / "handover.stl").read_text()
    paths = {}
    for kind, vehicle in (("urdf", URDF_VEHICLE), ("toml", toml_vehicle)):
        paths[kind] = folder / f"handover_{kind}.stl"
        paths[kind].write_text(re.sub(r'^vehicle "[^"]+"', f'vehicle "{vehicle}"', text,
                                      count=1, flags=re.M))
    return paths


def command_time(mission: Path, out: Path) -> tuple[float, int]:
    """Seconds of one `stlmission plan` process and its exit status."""
    command = [str(Path(sys.executable).with_name("stlmission")), "plan", str(mission),
               "--out", str(out)]
    started = time.perf_counter()
    status = subprocess.run(command, capture_output=True).returncode
    return time.perf_counter() - started, status


def run(repeats: int = 3, command: bool = True, out: Path = OUT) -> dict:
    """Loads and plans each mission ``repeats`` times, alternating (after one warm-up plan
    each), and runs the command as often when ``command``; medians [s] and ratios."""
    checks = Checks()
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        paths = missions(folder)
        vehicles = {kind: load_mission(path).compiled.vehicle for kind, path in paths.items()}
        checks.require("same_rigid_body", vehicles["urdf"] == vehicles["toml"],
                       "the TOML written from the URDF vehicle differs from it")
        for path in paths.values():  # warm-up: compiled dynamics, caches
            load_mission(path).plan()
        load_s: dict[str, list[float]] = {"urdf": [], "toml": []}
        plan_s: dict[str, list[float]] = {"urdf": [], "toml": []}
        verified: list[bool] = []
        for _ in range(repeats):
            for kind, path in paths.items():
                started = time.perf_counter()
                mission = load_mission(path)
                load_s[kind].append(time.perf_counter() - started)
                plan = mission.plan()
                plan_s[kind].append(plan.total_time)
                verified.append(plan.robustness >= plan.kappa - KAPPA_TOLERANCE)
        command_s: dict[str, list[float]] = {"urdf": [], "toml": []}
        statuses: list[int] = []
        if command:
            for index in range(repeats):
                for kind, path in paths.items():
                    seconds, status = command_time(path, folder / f"{kind}_{index}")
                    command_s[kind].append(seconds)
                    statuses.append(status)
    checks.require("plans_verified_at_least_kappa", all(verified), "a plan verified below kappa")
    if command:
        checks.require("commands_exit_0", all(s == 0 for s in statuses), f"exits {statuses}")

    def medians(table: dict[str, list[float]]) -> dict[str, float]:
        return {kind: statistics.median(times) for kind, times in table.items() if times}

    figures: dict = {"repeats": repeats, "load_s": medians(load_s), "plan_s": medians(plan_s)}
    figures["plan_ratio"] = figures["plan_s"]["urdf"] / figures["plan_s"]["toml"]
    figures["load_ratio"] = figures["load_s"]["urdf"] / figures["load_s"]["toml"]
    if command:
        figures["command_s"] = medians(command_s)
        figures["command_ratio"] = figures["command_s"]["urdf"] / figures["command_s"]["toml"]
    figures["target_ratio"] = 1.1
    return finish(out, figures, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-command", action="store_true",
                        help="skip timing the `stlmission plan` command")
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    result = run(arguments.repeats, not arguments.no_command, arguments.out)
    print(json.dumps({key: value for key, value in result.items() if key != "checks"}))
    print(f"plan: URDF {result['plan_s']['urdf']:.2f} s, TOML {result['plan_s']['toml']:.2f} s, "
          f"ratio {result['plan_ratio']:.3f}; load: URDF {result['load_s']['urdf'] * 1e3:.1f} "
          f"ms, TOML {result['load_s']['toml'] * 1e3:.1f} ms, ratio {result['load_ratio']:.2f}")
    if "command_ratio" in result:
        print(f"command: URDF {result['command_s']['urdf']:.2f} s, TOML "
              f"{result['command_s']['toml']:.2f} s, ratio {result['command_ratio']:.3f}")
    print(f"written to {arguments.out}")


if __name__ == "__main__":
    main()
