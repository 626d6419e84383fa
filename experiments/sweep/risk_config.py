"""The ``[risk]`` table of a sweep config: K, betas, delta, the levels (``"paper"``,
``"declared"``, position variances or level tables) and the attitude, as
`RiskSettings`."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from stlmission.compiler.toml_schema import Rule, is_number
from stlmission.experiments.risk.attitude import ATTITUDES
from stlmission.experiments.sweep.axes import reject_repeats
from stlmission.experiments.sweep.cells import DECLARED, PAPER, LevelSpec, RiskSettings
from stlmission.experiments.sweep.keys import KeyLocator
from stlmission.experiments.sweep.table_checks import checked_value, is_int, reject_unknown

__all__ = ["risk_settings"]

_RISK_KEYS = {"samples", "betas", "delta", "levels", "position_variances", "frame",
              "target", "smooth", "attitude", "adaptive", "observe_at"}
_LEVEL_KEYS = {"name", "frame", "position_mean", "position_variance", "rpy_mean",
               "rpy_variance"}


_DEFAULT = RiskSettings()
# the scalar keys of [risk] in the order they are checked: (default, check)
_RISK_RULES: dict[str, tuple[Any, Rule]] = {
    "samples": (_DEFAULT.samples, Rule(lambda v: is_int(v) and v >= 1,
                                       "K must be a positive integer, got {raw!r}")),
    "betas": (list(_DEFAULT.betas), Rule(
        lambda v: bool(v if isinstance(v, list) else [v]) and all(
            is_number(b) and 0 < b < 1 for b in (v if isinstance(v, list) else [v])),
        "every beta must be a number strictly between 0 and 1")),
    "delta": (_DEFAULT.delta, Rule(lambda v: is_number(v) and 0 < v < 1,
                                   "delta must be a number strictly between 0 and 1")),
    "target": (_DEFAULT.target, Rule(lambda v: is_number(v) and 0 <= v <= 1,
                                     "the target success rate must be in [0, 1]")),
    "smooth": (_DEFAULT.smooth, Rule(lambda v: isinstance(v, bool), "must be true or false")),
    "frame": (_DEFAULT.frame, Rule(lambda v: isinstance(v, str) and bool(v),
                                   "must be a frame name")),
    "attitude": (_DEFAULT.attitude, Rule(lambda v: v in ATTITUDES,
                                         f"must be one of {', '.join(ATTITUDES)}")),
    "adaptive": (_DEFAULT.adaptive, Rule(lambda v: isinstance(v, bool), "must be true or false")),
    "observe_at": (_DEFAULT.observe_at, Rule(lambda v: is_number(v) and v >= 0,
                                             "must be a time >= 0 s, got {raw!r}")),
}


def _number_triple(value: Any, key: str, where: KeyLocator) -> tuple[float, float, float]:
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise where.error(key, "must be a list of three numbers (x, y, z or roll, pitch, yaw)")
    return (float(value[0]), float(value[1]), float(value[2]))


def risk_settings(data: Mapping[str, Any], where: KeyLocator) -> RiskSettings:
    risk = where.table(data, "risk")
    reject_unknown(risk, _RISK_KEYS, "risk", where)
    values = {name: checked_value(risk, name, default, rule, "risk", where)
              for name, (default, rule) in _RISK_RULES.items()}
    samples, betas, delta, target, smooth, frame, attitude, adaptive, observe_at = (
        values.values())
    betas = betas if isinstance(betas, list) else [betas]
    reject_repeats(betas, "risk.betas", where)
    if "levels" in risk and "position_variances" in risk:
        raise where.error("risk.position_variances",
                          "give either 'levels' or 'position_variances', not both")
    levels: str | tuple[LevelSpec, ...] = DECLARED
    if "position_variances" in risk:
        raw = risk["position_variances"]
        if not isinstance(raw, list) or not raw or not all(
                isinstance(v, int | float) and not isinstance(v, bool) and v >= 0 for v in raw):
            raise where.error("risk.position_variances",
                              "must be a non-empty list of non-negative x, y variances [m^2]")
        reject_repeats(raw, "risk.position_variances", where)
        named: dict[str, Any] = {}
        for v in raw:  # a level is named after its variance, to 6 significant digits
            name = f"var{float(v):g}"
            if name in named:
                raise where.error("risk.position_variances",
                                  f"{named[name]} and {v} both give the level name '{name}'; "
                                  f"give variances that differ in their first 6 digits, or "
                                  f"name the levels with 'levels' tables")
            named[name] = v
        levels = tuple(LevelSpec(name, frame, (float(v), float(v), 0.0))
                       for name, v in named.items())
    elif "levels" in risk:
        raw = risk["levels"]
        if isinstance(raw, str):
            if raw not in (PAPER, DECLARED):
                raise where.error("risk.levels", f"'{raw}' is not a level set; use "
                                                 f"\"paper\", \"declared\" or a list of tables")
            levels = raw
        elif isinstance(raw, list) and raw:
            specs = []
            for index, level in enumerate(raw):
                key = f"risk.levels.{index}"
                if not isinstance(level, dict):
                    raise where.error("risk.levels", "a level is a table {name = ..., ...}")
                reject_unknown(level, _LEVEL_KEYS, key, where)
                level_name = level.get("name", f"level{index + 1}")
                if not isinstance(level_name, str):
                    raise where.error(f"{key}.name", "must be a string")
                triples = {k: _number_triple(level[k], f"{key}.{k}", where)
                           for k in ("position_mean", "position_variance", "rpy_mean",
                                     "rpy_variance") if k in level}
                specs.append(LevelSpec(level_name, str(level.get("frame", frame)), **triples))
            names = [s.name for s in specs]
            if len(set(names)) != len(names):
                twice = next(n for i, n in enumerate(names) if n in names[:i])
                raise where.error("risk.levels", f"two levels have the same name ('{twice}')")
            levels = tuple(specs)
        else:
            raise where.error("risk.levels", "must be \"paper\", \"declared\" or a non-empty "
                                             "list of level tables")
    return RiskSettings(samples=samples, betas=tuple(float(b) for b in betas),
                        delta=float(delta), levels=levels, frame=frame,
                        target=float(target), smooth=smooth, attitude=attitude,
                        adaptive=adaptive, observe_at=float(observe_at))
