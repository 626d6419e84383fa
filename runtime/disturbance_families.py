"""The seeded random disturbance families (gusts, impulses, wind, rotor loss, the worker
moving): each draws `Disturbances` from a seed and the ranges of its ``[random_<name>]``
table in the runtime config; `FAMILIES` is the one list of their names, read by sweep
configs, the runtime config and the sweep stages."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from stlmission.runtime.disturbances import (
    DEFAULT_WORKER_FRAME,
    Disturbances,
    Gust,
    Impulse,
    RotorLoss,
    Wind,
    WorkerMove,
)

__all__ = [
    "FAMILIES",
    "Family",
    "random_family",
    "random_gusts",
    "random_impulses",
    "random_rotor_loss",
    "random_wind",
    "random_worker",
]


def _ranges(family: str, ranges: Mapping[str, float] | None) -> Mapping[str, float]:
    if ranges is not None:
        return ranges
    from stlmission.runtime.config import load_runtime_config

    return load_runtime_config().random[family]


def _horizontal_direction(rng: np.random.Generator, vertical_max: float) -> np.ndarray:
    angle = rng.uniform(0.0, 2.0 * math.pi)
    vertical = rng.uniform(-vertical_max, vertical_max)
    horizontal = math.sqrt(1.0 - vertical * vertical)
    return np.array([horizontal * math.cos(angle), horizontal * math.sin(angle), vertical])


def random_gusts(seed: int, count: int = 1, ranges: Mapping[str, float] | None = None
                 ) -> Disturbances:
    """``count`` step gusts: magnitude, mostly horizontal direction, start and duration
    uniform within ``ranges`` (default ``[random_gusts]`` of specs/runtime.toml)."""
    r = _ranges("gusts", ranges)
    rng = np.random.default_rng(seed)
    gusts = []
    for _ in range(count):
        magnitude = rng.uniform(r["force_min"], r["force_max"])
        force = magnitude * _horizontal_direction(rng, r["vertical_max"])
        gusts.append(Gust(tuple(float(f) for f in force),  # type: ignore[arg-type]
                          float(rng.uniform(r["start_min"], r["start_max"])),
                          float(rng.uniform(r["duration_min"], r["duration_max"]))))
    return Disturbances(gusts=gusts, sources=[f"random_gusts(seed={seed}, count={count})"],
                        drawn=list(gusts))


def random_impulses(seed: int, count: int = 1, ranges: Mapping[str, float] | None = None
                    ) -> Disturbances:
    """``count`` horizontal impulses with magnitude and time uniform within ``ranges``."""
    r = _ranges("impulses", ranges)
    rng = np.random.default_rng(seed)
    impulses = []
    for _ in range(count):
        magnitude = rng.uniform(r["impulse_min"], r["impulse_max"])
        vector = magnitude * _horizontal_direction(rng, 0.0)
        impulses.append(Impulse(tuple(float(f) for f in vector),  # type: ignore[arg-type]
                                float(rng.uniform(r["start_min"], r["start_max"]))))
    return Disturbances(impulses=impulses,
                        sources=[f"random_impulses(seed={seed}, count={count})"],
                        drawn=list(impulses))


def random_wind(seed: int, ranges: Mapping[str, float] | None = None) -> Disturbances:
    """One horizontal wind: mean speed, sinusoidal amplitude and frequency within ``ranges``."""
    r = _ranges("wind", ranges)
    rng = np.random.default_rng(seed)
    direction = _horizontal_direction(rng, 0.0)
    wind = Wind(tuple(float(v) for v in rng.uniform(r["speed_min"], r["speed_max"]) * direction),
                r["drag"],
                amplitude=tuple(float(v) for v in rng.uniform(0.0, r["amplitude_max"]) * direction),
                frequency=float(rng.uniform(0.0, r["frequency_max"])),
                phase=float(rng.uniform(0.0, 2.0 * math.pi)))  # type: ignore[arg-type]
    return Disturbances(winds=[wind], sources=[f"random_wind(seed={seed})"], drawn=[wind])


def random_rotor_loss(seed: int, n_rotors: int, ranges: Mapping[str, float] | None = None
                      ) -> Disturbances:
    """One rotor losing efficiency: rotor, efficiency and start uniform within ``ranges``."""
    r = _ranges("rotor_loss", ranges)
    rng = np.random.default_rng(seed)
    loss = RotorLoss(int(rng.integers(1, n_rotors + 1)),
                     float(rng.uniform(r["efficiency_min"], r["efficiency_max"])),
                     float(rng.uniform(r["start_min"], r["start_max"])))
    return Disturbances(rotor_losses=[loss], sources=[f"random_rotor_loss(seed={seed})"],
                        drawn=[loss])


def random_worker(seed: int, frame: str = DEFAULT_WORKER_FRAME,
                  ranges: Mapping[str, float] | None = None) -> Disturbances:
    """The worker's frame jumping by a random horizontal offset and yaw within ``ranges``."""
    r = _ranges("worker", ranges)
    rng = np.random.default_rng(seed)
    offset = rng.uniform(0.0, r["offset_max"]) * _horizontal_direction(rng, 0.0)
    move = WorkerMove(frame, float(rng.uniform(r["start_min"], r["start_max"])),
                      tuple(float(v) for v in offset),  # type: ignore[arg-type]
                      float(rng.uniform(-r["yaw_max"], r["yaw_max"])))
    return Disturbances(workers=[move], sources=[f"random_worker(seed={seed})"], drawn=[move])


@dataclass(frozen=True)
class Family:
    """A seeded random family of sweeps: its ranges table (``[random_<ranges>]`` of the
    runtime config), the keys that table must have, and its draw from (seed, the vehicle's
    rotor count)."""

    ranges: str
    keys: tuple[str, ...]
    draw: Callable[[int, int], Disturbances]


# the one list of the family names: sweep configs, the runtime config and the sweep stages
FAMILIES: dict[str, Family] = {
    "gust": Family("gusts", ("force_min", "force_max", "vertical_max", "duration_min",
                             "duration_max", "start_min", "start_max"),
                   lambda seed, rotors: random_gusts(seed)),
    "impulse": Family("impulses", ("impulse_min", "impulse_max", "start_min", "start_max"),
                      lambda seed, rotors: random_impulses(seed)),
    "wind": Family("wind", ("speed_min", "speed_max", "amplitude_max", "frequency_max",
                            "drag"), lambda seed, rotors: random_wind(seed)),
    "rotor_loss": Family("rotor_loss", ("efficiency_min", "efficiency_max", "start_min",
                                        "start_max"),
                         lambda seed, rotors: random_rotor_loss(seed, rotors)),
    "worker": Family("worker", ("offset_max", "yaw_max", "start_min", "start_max"),
                     lambda seed, rotors: random_worker(seed)),
}


def random_family(name: str, seed: int, rotor_count: int) -> Disturbances:
    """One draw of the family ``name`` (a key of `FAMILIES`) seeded by ``seed``.

    Raises:
        ValueError: ``name`` is no family.
    """
    if name not in FAMILIES:
        raise ValueError(f"unknown disturbance family '{name}'; families are "
                         f"{', '.join(FAMILIES)}")
    return FAMILIES[name].draw(seed, rotor_count)
