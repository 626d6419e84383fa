"""A compiled mission's robustness and margins on trajectory tables (planned or flown)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.expressions import NUMPY
from stlmission.compiler.semantics.frame_signals import (
    frame_references,
    frame_signal,
    frame_signal_key,
)
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.robustness import (
    EXACT,
    TRACE_CHUNK,
    MonitorError,
    Semantics,
    evaluate,
)
from stlmission.compiler.semantics.signal_table import SignalTable
from stlmission.compiler.walk import (
    expressions,
    formula_horizon,
    predicate_expressions,
    predicates,
    signal_names,
)

# [steps] a t this close to k * step is sample k (CSV files round t to a few decimals)
GRID_TOLERANCE = 1e-3


def check_mission_samples(mission: CompiledMission, trajectory,
                          formula: ir.Formula | None = None) -> None:
    """MonitorError unless ``trajectory`` (one, or a batch) is the mission's samples for
    ``formula`` (default the spec; intervals in steps): at least the H + 1 its robustness
    at 0 reads, H its look-ahead (fewer only with `extend hold`, whose windows then hold the
    last one; more are read by a trace only) and, when it has a `t` column,
    t_k = k * step [s]. The evaluator reads row k as sample k, whatever its t."""
    columns = trajectory_columns(trajectory)
    lengths = sorted({np.shape(v)[-1] for v in columns.values() if np.ndim(v)})
    if len(lengths) > 1:
        raise MonitorError(f"the trajectory's columns have different lengths: {lengths}")
    if not lengths:
        return
    length, step = lengths[0], mission.step
    ahead = formula_horizon(formula if formula is not None else mission.formula, step)
    if length < ahead + 1 and not mission.extend_hold:
        raise MonitorError(
            f"the trajectory has {length} samples; the formula looks {ahead} steps of "
            f"{step:g} s ahead and needs {ahead + 1} (`extend hold` in the mission would hold "
            "the last one instead)")
    if "t" in columns:
        t = np.atleast_2d(columns["t"])
        grid = step * np.arange(length)
        off = np.argwhere(np.abs(t - grid) > GRID_TOLERANCE * step)
        if off.size:
            trace, row = (int(i) for i in off[0])
            raise MonitorError(
                f"the trajectory's t is off the mission's grid t_k = k * {step:g} s: row "
                f"{row + 1} has t = {t[trace, row]:g} s, not {grid[row]:g} s (resample it "
                "on the grid; `stlmission robustness --trajectory` does)")


def mission_signals(mission: CompiledMission, trajectory) -> tuple[dict[str, np.ndarray], bool]:
    """Vehicle signals (width, K, N+1) from a trajectory table or dict of arrays, every
    one the spec or the critical formula reads; also whether the input was a batch."""
    table, batched = mission_signal_table(mission, trajectory)
    return dict(table), batched


def mission_signal_table(mission: CompiledMission, trajectory) -> tuple[SignalTable, bool]:
    """`mission_signals` as a `SignalTable`: each signal built when the formula first reads
    it (a vector read by component, never stacked); the frames' signals computed here."""
    columns = trajectory_columns(trajectory)
    batched = any(np.ndim(v) >= 2 for v in columns.values())
    names = signal_names(mission.source.spec)
    if mission.source.critical is not None:
        names |= signal_names(mission.source.critical)
    values = SignalTable(columns, names, mission.rotor_count, mission.force_coefficient,
                         mission.dimension, mission.vehicle_kind)
    # each frame signal once per table, rather than once per predicate that reads it
    for ref in frame_references(_signal_references(mission)):
        values[frame_signal_key(ref)] = frame_signal(NUMPY, values, ref)
    return values, batched


def _signal_references(mission: CompiledMission) -> list[ir.SignalRef]:
    """Every signal reference of the spec and the critical formula."""
    formulas = [mission.source.spec] + ([mission.source.critical]
                                        if mission.source.critical is not None else [])
    return [e for f in formulas for p in predicates(f) for root in predicate_expressions(p)
            for e in expressions(root) if isinstance(e, ir.SignalRef)]


def mission_robustness(mission: CompiledMission, trajectory, *,
                       formula: ir.Formula | None = None, trace: bool = False,
                       frames: Mapping[str, FramePose] | None = None,
                       semantics: Semantics = EXACT) -> float | np.ndarray:
    """Exact (or ``semantics``) robustness of the spec (or ``formula``) on a trajectory;
    ``frames`` overrides frame poses (a batch of poses, a timed pose of as many samples as
    the trajectory, or a batch of timed tracks; see `FramePose`). A float for one trajectory,
    (K,) for a batch, (N+1,) or (K, N+1) with ``trace``."""
    rows = _batch_rows(trajectory, frames)
    if rows is not None:
        # signals and robustness a chunk of rows at a time: the signals' copies and derived
        # values (speed, course) then stay in cache for the walk that reads them
        return np.concatenate([
            mission_robustness(mission, part, formula=formula, trace=trace, frames=frames,
                               semantics=semantics) for part in rows])
    values, batched = mission_signal_table(mission, trajectory)
    batched = batched or any(pose.batch is not None for pose in (frames or {}).values())
    out = evaluate(formula if formula is not None else mission.formula, values,
                   regions=mission.regions, frames=mission.frame_poses(frames), trace=trace,
                   semantics=semantics)
    if not batched:
        out = out[0]
        return float(out) if not trace else out
    return out


def _batch_rows(trajectory, frames: Mapping[str, FramePose] | None
                ) -> list[dict[str, np.ndarray]] | None:
    """A dict of (K, N+1) columns larger than one `TRACE_CHUNK` as chunks of rows; None
    for anything else (one trajectory, a table, batches of poses)."""
    if not isinstance(trajectory, Mapping) or any(
            pose.batch is not None for pose in (frames or {}).values()):
        return None
    columns = {str(k): np.asarray(v, dtype=float) for k, v in trajectory.items()}
    shapes = {v.shape for v in columns.values() if v.ndim != 1}
    if len(shapes) != 1 or len(shape := shapes.pop()) != 2 or shape[0] * shape[1] <= TRACE_CHUNK:
        return None
    step = max(1, TRACE_CHUNK // shape[1])
    return [{k: v if v.ndim == 1 else v[start : start + step] for k, v in columns.items()}
            for start in range(0, shape[0], step)]


def mission_margins(mission: CompiledMission, trajectory, *,
                    frames: Mapping[str, FramePose] | None = None) -> dict[str, float]:
    """Margin of every named predicate where the spec needs it (see `margins.witness_masks`)
    on one trajectory, ``frames`` overriding frame poses (one pose each, timed or not)."""
    from stlmission.compiler.semantics.margins import definition_margins

    values, _ = mission_signals(mission, trajectory)
    return definition_margins(mission, {k: v[:, :1] for k, v in values.items()},
                              mission.frame_poses(frames))


def prefix_robustness_bound(mission: CompiledMission, prefix, *,
                            frames: Mapping[str, FramePose] | None = None) -> float:
    """An upper bound on the exact robustness of the spec over every continuation, to the
    mission's N+1 samples, of ``prefix`` (a trajectory table of the samples 0..j flown or
    fixed so far), ``frames`` overriding frame poses (one pose each; a timed one has N+1
    samples). <= 0: no continuation can satisfy the spec (e.g. the start state already
    violates it in that pose); see `bounds.continuation_bounds`."""
    from stlmission.compiler.semantics.bounds import continuation_bounds

    values, batched = mission_signals(mission, prefix)
    known = next(iter(values.values())).shape[2]
    if batched and next(iter(values.values())).shape[1] != 1:
        raise MonitorError("prefix_robustness_bound takes one prefix, not a batch")
    if known > mission.steps + 1:
        raise MonitorError(f"a prefix of {known} samples is longer than the mission's "
                           f"{mission.steps + 1}")
    return continuation_bounds(mission.formula, values, known, mission.regions,
                               mission.frame_poses(frames), mission.steps + 1)[1]


def trajectory_columns(trajectory) -> dict[str, np.ndarray]:
    """The numeric columns of a DataFrame, a pyarrow Table or a dict of arrays."""
    if isinstance(trajectory, Mapping):
        return {str(k): np.asarray(v, dtype=float) for k, v in trajectory.items()}
    if hasattr(trajectory, "to_pandas"):  # pyarrow Table
        trajectory = trajectory.to_pandas()
    if hasattr(trajectory, "columns"):
        from pandas.api.types import is_numeric_dtype

        return {str(c): trajectory[c].to_numpy(dtype=float) for c in trajectory.columns
                if is_numeric_dtype(trajectory[c].dtype)}
    raise TypeError("a trajectory is a DataFrame, a pyarrow Table or a dict of arrays")
