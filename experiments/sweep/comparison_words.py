"""The comparisons in words: what moving along one axis changes in a plan's figures, for
one setting of the other axes ("raises the energy by 0.04 % of hovering (100.12 ->
100.16)") and over all of them ("lowers the energy by 0.03 to 0.04 % of hovering")."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from stlmission.experiments.sweep.plan_labels import axis_name, value_text

__all__ = ["Metric", "change_words", "overall_sentence"]

# (column, name, unit, scale, format) as in `plan_findings.PLAN_METRICS`
Metric = tuple[str, str, str, float, str]


def _tiny(spec: str) -> float:
    """Half the last shown digit of format ``spec`` (".2f" -> 0.005): smaller is no change."""
    return 0.5 * 10 ** -int(spec[1:-1])


def change_words(name: str, unit: str, before: float, after: float, spec: str) -> str:
    """The change of one figure in words, e.g. "lowers the peak speed by 0.05 m/s (1.30 ->
    1.25)"; "not recorded" when either value is missing."""
    delta = after - before
    if not (math.isfinite(before) and math.isfinite(after)):
        return f"{name} not recorded"
    if abs(delta) < _tiny(spec):
        return f"leaves the {name} unchanged ({before:{spec}} {unit})"
    verb = "raises" if delta > 0 else "lowers"
    return (f"{verb} the {name} by {abs(delta):{spec}} {unit} "
            f"({before:{spec}} -> {after:{spec}})")


def overall_sentence(axis: str, value: object, base: object, metrics: Sequence[Metric],
                     changes: Mapping[tuple[object, int], Sequence[tuple[float, float]]],
                     settings: int, total: int | None = None) -> str:
    """One sentence for ``value`` vs ``base`` over every setting of the other axes: per
    figure the range of the change. ``changes[(value, m)]`` holds the (before, after)
    pairs of metric ``m``, one per setting of the ``settings`` that have both values (of
    ``total`` settings; default all)."""
    words = []
    for m, (_, name, unit, _, spec) in enumerate(metrics):
        pairs = [p for p in changes.get((value, m), []) if all(map(math.isfinite, p))]
        if not pairs:
            continue
        deltas = [after - before for before, after in pairs]
        low, high = min(deltas), max(deltas)
        tiny = _tiny(spec)
        if max(abs(low), abs(high)) < tiny:
            words.append(f"leaves the {name} unchanged")
            continue
        if low > -tiny and high > 0 or high < tiny and low < 0:
            verb = "raises" if high > 0 else "lowers"
            a, b = sorted((abs(low), abs(high)))
            amount = (f"{a:{spec}}" if f"{a:{spec}}" == f"{b:{spec}}"
                      else f"{a:{spec}} to {b:{spec}}")
            words.append(f"{verb} the {name} by {amount} {unit}")
        else:
            words.append(f"changes the {name} by {low:+{spec}} to {high:+{spec}} {unit}")
    total = settings if total is None else total
    if total > settings:
        where = (f" (in {settings} of the {total} settings of the other axes; the others "
                 f"lack one of the two values)")
    else:
        where = f" (in all {settings} settings of the other axes)" if settings > 1 else ""
    return (f"{axis_name(axis)} = {value_text(value)} vs {value_text(base)}{where}: "
            + ", ".join(words) + ".")
