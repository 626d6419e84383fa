"""The flights a sweep flew, from its flights and replans records: per plan the flights
that triggered a recovery, recoveries and fallbacks, entries into rho_hat < 0, the least
rho_hat [m] and the recovery solve times [ms]."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from stlmission.experiments.sweep.plan_labels import plan_labels

__all__ = ["MISSION_FLIGHT_COLUMNS", "flight_sentence", "flight_table"]

# flight columns engineer `runtime` adds; used when present
MISSION_FLIGHT_COLUMNS = ("mission_robustness", "mission_satisfied", "mission_replans")


def flight_table(flights: pd.DataFrame, replans: pd.DataFrame | None) -> pd.DataFrame:
    """Per plan (``flights``, ``replans``: the records): flights, flights that triggered,
    triggers, recoveries, fallbacks, collisions (entries into rho_hat < 0), least rho_hat
    [m], recovery solve time median and max [ms], and the mission columns when the
    records carry them."""
    flights = flights.assign(label=plan_labels(flights.drop(columns=["seed"],
                                                            errors="ignore")))
    # one row per plan: its plan key (a label can name several plans), else its label
    flights = flights.assign(_plan=flights["plan_key"].fillna(flights["label"])
                             if "plan_key" in flights else flights["label"])
    keys = ["run_id", "flight"]
    rows = []
    for key, part in flights.groupby(keys, sort=False):
        part = part.sort_values("t") if "t" in part else part
        rho = part["rho_hat"].to_numpy(dtype=float) if "rho_hat" in part else np.array([])
        below = rho < 0.0
        row = {"_plan": part["_plan"].iloc[0], "label": part["label"].iloc[0],
               "run_id": key[0], "flight": key[1],
               "least_rho_hat": float(np.nanmin(rho)) if rho.size else math.nan,
               "collisions": int(below[0]) + int(np.sum(below[1:] & ~below[:-1]))
               if rho.size else math.nan}  # no rho_hat: unknown, not "none"
        for column in MISSION_FLIGHT_COLUMNS:
            if column in part:
                row[column] = part[column].iloc[-1]
        rows.append(row)
    per_flight = pd.DataFrame(rows)
    events = replans if replans is not None and len(replans) else pd.DataFrame(
        columns=[*keys, "status", "fallback", "solve_time"])
    solved = events[events["status"] != "monitor only"] if "status" in events else events
    fallback = solved["fallback"].fillna(False).astype(bool) if "fallback" in solved else (
        pd.Series(False, index=solved.index))
    counts = pd.DataFrame({
        "triggers": events.groupby(keys).size(),
        "recoveries": solved[~fallback].groupby(keys).size(),
        "fallbacks": solved[fallback].groupby(keys).size(),
    })
    per_flight = per_flight.merge(counts.reset_index(), on=keys, how="left")
    for column in ("triggers", "recoveries", "fallbacks"):
        per_flight[column] = per_flight[column].fillna(0).astype(int)
    solved = solved.merge(per_flight[[*keys, "_plan"]], on=keys)
    table = per_flight.groupby("_plan", sort=False).agg(
        label=("label", "first"),
        flights=("flight", "size"), triggered=("triggers", lambda s: int((s > 0).sum())),
        triggers=("triggers", "sum"), recoveries=("recoveries", "sum"),
        fallbacks=("fallbacks", "sum"),
        collisions=("collisions", lambda s: s.sum(min_count=len(s))),
        least_rho_hat=("least_rho_hat", "min"))
    times = solved.groupby("_plan")["solve_time"]
    table["solve_time_median_ms"] = times.median() * 1e3
    table["solve_time_max_ms"] = times.max() * 1e3
    by_plan = per_flight.groupby("_plan")
    if "mission_satisfied" in per_flight:
        table["mission_satisfied"] = by_plan["mission_satisfied"].apply(
            lambda s: int(s.fillna(False).astype(bool).sum()))
    if "mission_robustness" in per_flight:
        table["least_mission_robustness"] = by_plan["mission_robustness"].min()
    if "mission_replans" in per_flight:
        table["mission_replans"] = by_plan["mission_replans"].sum()
    return table.sort_values("label", kind="stable").reset_index(drop=True)


def flight_sentence(table: pd.DataFrame, all_times: pd.Series) -> str:
    """The flights in one sentence (``table``: `flight_table`; ``all_times``: every
    recovery solve time [s])."""
    flights, triggered = int(table["flights"].sum()), int(table["triggered"].sum())
    recoveries, fallbacks = int(table["recoveries"].sum()), int(table["fallbacks"].sum())
    collisions = table["collisions"].sum(min_count=len(table))
    if not math.isfinite(collisions):
        intruded = "whether any left the workspace or entered a forbidden region is not " \
                   "recorded (no rho_hat)"
    elif collisions:
        intruded = (f"{int(collisions)} entr{'y' if collisions == 1 else 'ies'} into a "
                    f"forbidden region or out of the workspace (rho_hat < 0)")
    else:
        intruded = "none left the workspace or entered a forbidden region (rho_hat >= 0)"
    least = table["least_rho_hat"].min()
    margin = (f"least critical margin rho_hat {least:.3f} m" if math.isfinite(least)
              else "no critical margin rho_hat recorded")
    outcome = (f"{triggered} triggered a recovery ({recoveries} recoveries, {fallbacks} "
               f"fallbacks)" if triggered else "none triggered a recovery")
    text = f"{flights} flights: {outcome}; {intruded}; {margin}"
    if len(all_times):
        text += (f"; recovery solve time median {all_times.median() * 1e3:.1f} ms, "
                 f"max {all_times.max() * 1e3:.1f} ms")
    if "mission_satisfied" in table:
        text += f"; {int(table['mission_satisfied'].sum())} of {flights} satisfied the mission"
    return text + "."
