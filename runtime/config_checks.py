"""The runtime config's checks across keys and sections, its bounds, and its errors.

`RuntimeConfigError` is ``file: key: plain sentence``; an error caused by a ``--runtime``
override names the override (`blame_overrides`). `runtime.config` reads the file and runs
`check_sections` after each section's own checks (and on `RuntimeConfig.replace`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from stlmission.compiler.toml_schema import did_you_mean, first_unknown, is_number

if TYPE_CHECKING:  # the sections are dataclasses of runtime.config, which imports this
    from stlmission.runtime.config import MonitorConfig, ReplannerConfig

__all__ = [
    "CONTROL_PERIOD_MIN",
    "PLANT_STEP_MIN",
    "SOLVERS",
    "STEPS_PER_PERIOD_MAX",
    "TAIL_MAX",
    "RuntimeConfigError",
    "blame_overrides",
    "check_sections",
    "random_ranges",
]

SOLVERS = ("sqpmethod", "fatrop", "ipopt")


class RuntimeConfigError(ValueError):
    """A runtime config file or override is malformed: ``file: key: sentence``.

    A check across keys (``t_c < T_e``, the nested periods) also carries the ``keys`` it
    reads and a ``sentence`` naming each of them, so an error caused by a ``--runtime``
    override can name the override instead of a key the user did not touch."""

    def __init__(self, message: str, keys: tuple[str, ...] = (), sentence: str = "") -> None:
        super().__init__(message)
        self.keys = keys
        self.sentence = sentence


# bounds a flight needs to run in memory and time (docs/runtime.md, "Runtime settings")
TAIL_MAX = 600.0  # [s] [simulation] tail: ten minutes held after the plan's end
PLANT_STEP_MIN = 1e-5  # [s] [plant] step: 10 microseconds, 100 times finer than the default
CONTROL_PERIOD_MIN = 1e-4  # [s] [controller] period: a 10 kHz control loop
STEPS_PER_PERIOD_MAX = 100  # [-] plant steps per control period (unrolled in the compiled step)


def blame_overrides(error: RuntimeConfigError, source: str, overrides: Mapping[str, str],
                    flag: str) -> RuntimeConfigError:
    """``error`` as the user caused it: a bad overridden value, or a check across keys one
    of which the user overrode, is the flag's fault, not the file's, and names the
    overrides it reads (``--runtime monitor.T_e=0.1: the budget replanner.t_c ...``); an
    error in keys no override touched stays the file's."""
    given = [key for key in overrides if key in error.keys]
    if given:
        items = ", ".join(f"{flag} {key}={overrides[key]}" for key in given)
        return RuntimeConfigError(f"{items}: {error.sentence}", error.keys, error.sentence)
    for key, text in overrides.items():
        head = f"{source}: {key}: "
        if str(error).startswith(head):
            return RuntimeConfigError(f"{flag} {key}={text}: {str(error)[len(head):]}")
    return error


def check_sections(sections: Mapping[str, Any], source: str) -> None:
    """The checks across fields and sections, and the bounds a flight needs (a field's own
    type and sign are `from_table`'s; these run on `RuntimeConfig.replace` too)."""
    replanner: ReplannerConfig = sections["replanner"]
    if replanner.solver not in SOLVERS:
        raise RuntimeConfigError(
            f"{source}: replanner.solver: expected one of {list(SOLVERS)}, "
            f"got {replanner.solver!r}")
    monitor: MonitorConfig = sections["monitor"]
    if replanner.t_c >= monitor.T_e:
        raise _across(source, ("replanner.t_c", "monitor.T_e"),
                      f"the budget t_c ({replanner.t_c} s) must be shorter than the event "
                      f"period T_e ({monitor.T_e} s)",
                      f"the budget replanner.t_c ({replanner.t_c} s) must be shorter than "
                      f"the event period monitor.T_e ({monitor.T_e} s)")
    tail = sections["simulation"].tail
    if tail > TAIL_MAX:
        raise RuntimeConfigError(
            f"{source}: simulation.tail: must be at most {TAIL_MAX:g} s (ten minutes flown "
            f"after the plan's end), got {tail:g}")
    _check_periods(sections, source)


def _check_periods(sections: Mapping[str, Any], source: str) -> None:
    """The nested time steps: plant step <= control period <= event period, and a plant
    step and control period fine enough but not so fine that a flight never ends."""
    plant, controller = sections["plant"], sections["controller"]
    monitor = sections["monitor"]
    for name, value, least, meaning in (
            ("plant.step", plant.step, PLANT_STEP_MIN, "100 times finer than the default"),
            ("controller.period", controller.period, CONTROL_PERIOD_MIN,
             "a 10 kHz control loop")):
        if value < least:
            raise RuntimeConfigError(f"{source}: {name}: must be at least {least:g} s "
                                     f"({meaning}), got {value:g}")
    pairs = (("plant.step", plant.step, "controller.period", controller.period),
             ("controller.period", controller.period, "monitor.T_e", monitor.T_e))
    for name, value, bound_name, bound in pairs:
        if value > bound:
            raise _across(source, (name, bound_name),
                          f"{value} s is longer than {bound_name} ({bound} s); it must not be",
                          f"{name} ({value} s) is longer than {bound_name} ({bound} s); "
                          "it must not be")
    steps = controller.period / plant.step
    if steps > STEPS_PER_PERIOD_MAX + 0.5:
        raise _across(source, ("plant.step", "controller.period"),
                      f"{steps:.4g} plant steps per control period (controller.period "
                      f"{controller.period} s); at most {STEPS_PER_PERIOD_MAX}",
                      f"{steps:.4g} plant steps per control period (controller.period "
                      f"{controller.period} s / plant.step {plant.step} s); at most "
                      f"{STEPS_PER_PERIOD_MAX}")


def _across(source: str, keys: tuple[str, ...], sentence: str, standalone: str
            ) -> RuntimeConfigError:
    """The error of a check across ``keys``: ``source: keys[0]: sentence``, carrying the
    ``standalone`` sentence (naming every key) for an override to be blamed with."""
    return RuntimeConfigError(f"{source}: {keys[0]}: {sentence}", keys, standalone)


def random_ranges(value: Any, keys: tuple[str, ...], where: str) -> dict[str, float]:
    """A ``[random_<family>]`` table: exactly ``keys``, finite, non-negative numbers, each
    ``*_min`` at most its ``*_max``."""
    if not isinstance(value, Mapping):
        raise RuntimeConfigError(f"{where}: expected a table")
    unknown = first_unknown(value, keys)
    if unknown is not None:
        raise RuntimeConfigError(f"{where}.{unknown}: unknown key{did_you_mean(unknown, keys)}")
    missing = next((key for key in keys if key not in value), None)
    if missing is not None:
        raise RuntimeConfigError(f"{where}.{missing}: missing key")
    ranges: dict[str, float] = {}
    for key, raw in value.items():
        if not is_number(raw, finite=True):
            raise RuntimeConfigError(f"{where}.{key}: expected a finite number, got {raw!r}")
        if raw < 0:
            raise RuntimeConfigError(f"{where}.{key}: must be >= 0, got {raw}")
        ranges[key] = float(raw)
    for key, low in ranges.items():
        high_key = key.removesuffix("_min") + "_max"
        if key.endswith("_min") and high_key in ranges and low > ranges[high_key]:
            raise RuntimeConfigError(f"{where}.{key}: {low:g} is above {high_key} "
                                     f"({ranges[high_key]:g})")
    return ranges
