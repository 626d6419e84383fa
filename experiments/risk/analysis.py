"""Uncertainty-aware risk analysis of a fixed plan (paper: "Uncertainty-aware risk analysis").

A frame's pose (e.g. the operator's) is uncertain: a diagonal Gaussian over its position
[m] and roll, pitch, yaw [rad] in the world frame (``ir.FrameUncertainty``). K realisations
are drawn with a seeded ``numpy.random.default_rng``; every region declared ``in`` that frame
moves and rotates with each realisation while the plan's trajectory stays fixed. The exact
robustness of the whole spec (optionally the smooth one and each named predicate's margin)
is evaluated for all K realisations at once (no Python loop over realisations), and the
risk statistics of ``stlmission.experiments.risk.measures`` summarise the K values.

Conventions (README, "Risk analysis")
-------------------------------------
* Loss ``Z = -robustness``; VaR and CVaR are of Z (large is bad). ``robustness_at_least =
  -VaR_beta``: on the samples, with probability >= beta the robustness is >= that value;
  ``robustness_at_least_certified = -VaR_upper``: the same holds for the true distribution
  with confidence ``1 - delta``. ``robustness_tail_mean = -CVaR_beta`` is the mean
  robustness of the worst ``1 - beta`` of realisations.
* A realisation violates the spec when its robustness is ``<= 0``.
* ``delta`` is the failure probability of every confidence statement; all VaR/CVaR bounds
  of one level share one DKW band and hold simultaneously with probability >= 1 - delta.
* Sampling: position ~ N(position_mean, diag(position_variance)), rpy ~ N(rpy_mean,
  diag(rpy_variance)), independent per axis; the rotation is R = Rz(yaw) Ry(pitch)
  Rx(roll) (frame to world), as for declared frames.

Support of the robustness (for the CVaR bounds)
-----------------------------------------------
The CVaR bounds of Lindemann et al. need an a-priori interval ``[rho_min, rho_max]`` that
contains the robustness of *every* realisation (not the sample range). We derive it by
interval evaluation of the formula (`robustness_support`): exact robustness is monotone
in every atom of a formula in negation normal form (``min``/``max``/temporal windows are
monotone; ``not`` and the left side of ``->`` flip the bound), so evaluating the formula
once on per-time lower bounds and once on per-time upper bounds of the atoms gives sound
bounds. An atom that does not depend on an uncertain frame is known exactly (its trace on
the fixed trajectory). ``position in R`` with R in an uncertain frame is at most R's
inradius / scale for *any* pose (Chebyshev radius of the polytope; half the smallest side
of a box) and, because the Gaussian translation is unbounded, has no finite lower bound.
Hence ``rho_max`` is finite whenever the spec is a conjunction with a deterministic or
region-bounded part (the handover: ``always ws`` and the handover box), and ``rho_min`` is
``-inf`` as soon as the spec needs to be *inside* a moving region. Consequences:
the CVaR **lower** bound (which only needs ``z_min = -rho_max``) is reported and sound; the
CVaR **upper** bound is ``+inf`` when ``rho_min = -inf``: no finite upper bound of the
true CVaR follows from K samples of an unbounded loss, and we do not pretend otherwise.
The smooth robustness is below the exact one (NNF), so ``rho_max`` bounds it too; its
lower support is taken as ``-inf``.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from stlmission.compiler import ir
from stlmission.compiler.normalize import intervals_to_steps
from stlmission.compiler.semantics.geometry import (
    FramePose,
    deepest_margin,
    rotation_matrices,
    shape_faces,
)
from stlmission.compiler.semantics.margins import witness_masks
from stlmission.compiler.semantics.robustness import (
    EXACT,
    Semantics,
    SmoothSemantics,
    _Evaluator,
    _hold,
)
from stlmission.compiler.semantics.trajectory import mission_signals
from stlmission.compiler.walk import formula_horizon
from stlmission.experiments.risk.measures import (
    _clopper_pearson_lower,
    risk_table,
    violation_probability,
)
from stlmission.mission import Mission

__all__ = [
    "PAPER_POSITION_VARIANCES",
    "RiskLevel",
    "RiskResult",
    "analyse_risk",
    "batch_robustness",
    "cvar_lower_bound",
    "paper_levels",
    "piecewise_linear_trajectory",
    "robustness_support",
    "sample_frame_poses",
    "trajectory_plan_id",
]

# Paper eq. humanPoses: x and y position variances [m^2] of the four levels (z: 0).
PAPER_POSITION_VARIANCES: tuple[float, ...] = (0.125, 0.25, 0.5, 0.75)
PAPER_RPY_MEAN: tuple[float, float, float] = (0.07, 0.07, 0.09)  # [rad]
PAPER_RPY_VARIANCE: tuple[float, float, float] = (0.09, 0.09, 0.52)  # [rad^2]

# Realisations evaluated per chunk: bounds the working memory (~ chunk x samples x 8 B per
# live trace) without a per-realisation loop.
_CHUNK = 256


# ------------------------------------------------------------------------------ sampling


def sample_frame_poses(
    uncertainty: ir.FrameUncertainty, K: int, rng: np.random.Generator
) -> FramePose:
    """Draw K poses of ``uncertainty.frame`` from its diagonal Gaussian.

    Position [m] ~ N(position_mean, diag(position_variance [m^2])) and roll, pitch, yaw
    [rad] ~ N(rpy_mean, diag(rpy_variance [rad^2])), all independent, world frame. The
    draw order is fixed (positions (K, 3) first, then angles (K, 3)), so a seeded
    generator gives reproducible poses. Returns a `FramePose` with position (K, 3) and
    rotation (K, 3, 3) = Rz Ry Rx of the drawn angles.
    """
    if isinstance(K, bool) or not isinstance(K, int | np.integer) or K < 1:
        raise ValueError(f"K must be a positive integer number of realisations, got {K!r}")
    pos_sd = _std(uncertainty.position_variance, "position variance")
    rpy_sd = _std(uncertainty.rpy_variance, "rpy variance")
    position = np.asarray(uncertainty.position_mean, float) + rng.standard_normal((K, 3)) * pos_sd
    rpy = np.asarray(uncertainty.rpy_mean, float) + rng.standard_normal((K, 3)) * rpy_sd
    return FramePose(position, rotation_matrices(rpy))


def _std(variance: Sequence[float], what: str) -> np.ndarray:
    values = np.asarray(variance, dtype=float)
    if values.shape != (3,) or not np.all(np.isfinite(values)) or np.any(values < 0):
        raise ValueError(f"the {what} must be three finite non-negative numbers, got {variance}")
    return np.sqrt(values)


def _sample_rpy(pose: FramePose) -> np.ndarray:
    """Recover (K, 3) roll, pitch, yaw from Rz Ry Rx rotations (|pitch| < pi/2)."""
    R = pose.rotation
    roll = np.arctan2(R[:, 2, 1], R[:, 2, 2])
    pitch = -np.arcsin(np.clip(R[:, 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    return np.stack([roll, pitch, yaw], axis=1)


# -------------------------------------------------------------------------------- levels


@dataclass(frozen=True)
class RiskLevel:
    """One uncertainty level: a name and the frame uncertainties it samples."""

    name: str
    uncertainties: tuple[ir.FrameUncertainty, ...]


def paper_levels(frame: str = "operator") -> tuple[RiskLevel, ...]:
    """The paper's four levels (eq. humanPoses): x, y position variance 0.125, 0.25, 0.5,
    0.75 m^2 (z: 0) about the origin; attitude mean (0.07, 0.07, 0.09) rad, variance
    (0.09, 0.09, 0.52) rad^2."""
    return tuple(
        RiskLevel(
            f"p{i}_hum",
            (ir.FrameUncertainty(frame, (0.0, 0.0, 0.0), (v, v, 0.0), PAPER_RPY_MEAN,
                                 PAPER_RPY_VARIANCE),),
        )
        for i, v in enumerate(PAPER_POSITION_VARIANCES, start=1)
    )


# ------------------------------------------------------------------------ trajectories


def piecewise_linear_trajectory(
    waypoints: Sequence[Sequence[float]],
    times: Sequence[float],
    step: float,
    horizon: float,
    rotor_count: int = 6,
    rotor_speed: float = 60.0,
) -> pd.DataFrame:
    """A trajectory table through ``waypoints`` [m] reached at ``times`` [s].

    Positions are linearly interpolated on t = 0, step, ..., horizon (held after the last
    waypoint); velocity [m/s] is the forward difference (0 at the end), yaw [rad] follows
    the course while moving (held at rest), roll = pitch = 0, angular velocity 0, and
    every rotor spins at ``rotor_speed`` [Hz]. Meant for tests and benchmarks.
    """
    points = np.asarray(waypoints, dtype=float)
    stamps = np.asarray(times, dtype=float)
    t = np.round(np.arange(0.0, horizon + step / 2, step), 12)
    position = np.stack([np.interp(t, stamps, points[:, i]) for i in range(3)], axis=1)
    velocity = np.zeros_like(position)
    velocity[:-1] = np.diff(position, axis=0) / step
    speed = np.linalg.norm(velocity[:, :2], axis=1)
    yaw = np.zeros(t.size)
    current = 0.0
    for k in range(t.size):
        if speed[k] > 1e-9:
            current = math.atan2(velocity[k, 1], velocity[k, 0])
        yaw[k] = current
    table = {"t": t}
    for i, axis in enumerate("xyz"):
        table[f"p_{axis}"] = position[:, i]
    table.update(roll=np.zeros(t.size), pitch=np.zeros(t.size), yaw=yaw)
    for i, axis in enumerate("xyz"):
        table[f"v_{axis}"] = velocity[:, i]
    for axis in "xyz":
        table[f"omega_{axis}"] = np.zeros(t.size)
    for j in range(1, rotor_count + 1):
        table[f"rotor_speed_{j}"] = np.full(t.size, float(rotor_speed))
    return pd.DataFrame(table)


def trajectory_plan_id(trajectory: pd.DataFrame) -> str:
    """A plan id from the numeric content of a trajectory (sha256, 16 hex digits)."""
    digest = hashlib.sha256()
    for column in sorted(trajectory.columns):
        digest.update(str(column).encode())
        digest.update(np.ascontiguousarray(trajectory[column].to_numpy(dtype=float)).tobytes())
    return digest.hexdigest()[:16]


# -------------------------------------------------------------------------- robustness


def _signals(mission: Mission, trajectory) -> dict[str, np.ndarray]:
    values, batched = mission_signals(mission, trajectory)
    if batched:
        raise ValueError("risk analysis takes one fixed trajectory, not a batch")
    return values


def batch_robustness(
    mission: Mission,
    trajectory,
    poses: Mapping[str, FramePose],
    *,
    formula: ir.Formula | None = None,
    semantics: Semantics = EXACT,
    trace: bool = False,
    signals: Mapping[str, np.ndarray] | None = None,
    chunk: int = _CHUNK,
) -> np.ndarray:
    """Robustness (K,) (or traces (K, N+1) with ``trace``) of one fixed trajectory under K
    poses of some frames (each `FramePose` with (K, 3) position [m] and (K, 3, 3)
    rotation, frame to world).

    Frames not in ``poses`` keep their nominal pose. Vectorised over K: the vehicle's
    coordinates in each sampled frame are computed once per frame, regions in fixed
    frames are evaluated once on the fixed trajectory and broadcast, and realisations are
    processed in chunks of ``chunk`` (memory and cache locality); the result equals
    `Mission.robustness` evaluated pose by pose.
    """
    values = dict(signals) if signals is not None else _signals(mission, trajectory)
    formula = formula if formula is not None else mission.formula
    Ks = {np.shape(p.position)[0] for p in poses.values()}
    if len(Ks) != 1:
        raise ValueError("all sampled frames need the same number of realisations")
    K = Ks.pop()
    length = next(iter(values.values())).shape[2]
    horizon = formula_horizon(formula, 1.0)
    pad = horizon if trace else max(0, horizon - (length - 1))
    padded = {k: _hold(v, pad) for k, v in values.items()}
    regions = mission.regions
    nominal = mission.frame_poses()
    outputs = []
    for start in range(0, K, chunk):
        stop = min(start + chunk, K)
        moving = {name: FramePose(np.asarray(p.position[start:stop], float),
                                  np.asarray(p.rotation[start:stop], float))
                  for name, p in poses.items()}
        evaluator = _BatchEvaluator(padded, regions, nominal, semantics, moving, stop - start)
        out = np.broadcast_to(evaluator.formula(formula), (stop - start, length + pad))
        outputs.append(np.array(out[:, :length]) if trace else np.array(out[:, 0]))
    return np.concatenate(outputs, axis=0)


class _BatchEvaluator(_Evaluator):
    """The robustness walk on one fixed trajectory (signals with batch 1) and a batch of
    ``batch`` poses of the ``moving`` frames."""

    def __init__(self, signals, regions, frames, semantics: Semantics,
                 moving: Mapping[str, FramePose], batch: int):
        super().__init__(signals, regions, frames, semantics)
        self.batch = batch
        self.moving = moving
        self._coordinates: dict[tuple[str, ir.Expr], list[np.ndarray]] = {}

    def _frame_coordinates(self, frame: str, expr: ir.Expr) -> list[np.ndarray]:
        """q_i[k, t] = sum_j R[k, j, i] (p[t, j] - o[k, j]): the point in each sampled
        frame, as three (batch, L) arrays."""
        key = (frame, expr)
        if key not in self._coordinates:
            p = np.asarray(self.expr(expr))[:, 0, :]  # (3, L): signals are (width, K, L)
            pose = self.moving[frame]
            R, o = pose.rotation, pose.position
            coords = []
            for i in range(3):
                q = np.multiply.outer(R[:, 0, i], p[0])
                q += np.multiply.outer(R[:, 1, i], p[1])
                q += np.multiply.outer(R[:, 2, i], p[2])
                q -= (R[:, :, i] * o).sum(axis=1)[:, None]
                coords.append(q)
            self._coordinates[key] = coords
        return self._coordinates[key]

    def _until(self, interval: ir.Interval, lhs: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Exact until with in-place buffers (same recursion as `compiler.robustness`)."""
        if self.semantics is not EXACT or not isinstance(interval, ir.StepInterval):
            return super()._until(interval, lhs, rhs)
        lo, hi = interval.lo, interval.hi
        shape = np.broadcast_shapes(lhs.shape, rhs.shape, (self.batch, self.length))
        out = np.empty(shape)
        np.minimum(lhs, rhs, out=out)
        buffer = np.empty(shape)
        for _ in range(hi - lo):
            buffer[:, :-1] = out[:, 1:]
            buffer[:, -1] = out[:, -1]
            np.maximum(buffer, rhs, out=buffer)
            np.minimum(buffer, lhs, out=buffer)
            out, buffer = buffer, out
        if lo > 0:
            shifted = out[:, np.minimum(np.arange(out.shape[1]) + lo, out.shape[1] - 1)]
            return np.minimum(self.semantics.window_min(lhs, 0, lo - 1), shifted)
        return out

    def predicate(self, p: ir.Predicate) -> np.ndarray:
        if isinstance(p, ir.InRegion) and p.region in self.regions:
            region = self.regions[p.region]
            if region.frame in self.moving:
                q = self._frame_coordinates(region.frame, p.expr)
                if isinstance(region.shape, ir.Box):
                    lo, hi = np.asarray(region.shape.lo), np.asarray(region.shape.hi)
                    centre, half = (lo + hi) / 2, (hi - lo) / 2
                    out = None
                    d = np.empty_like(q[0])
                    for i in range(3):
                        np.subtract(q[i], centre[i], out=d)
                        np.abs(d, out=d)
                        np.subtract(half[i], d, out=d)
                        if out is None:
                            out, d = d, np.empty_like(d)
                        else:
                            np.minimum(out, d, out=out)
                else:
                    normals, offsets = shape_faces(region.shape)
                    out = None
                    for n, b in zip(normals, offsets, strict=True):
                        d = b - (n[0] * q[0] + n[1] * q[1] + n[2] * q[2])
                        out = d if out is None else np.minimum(out, d, out=out)
                return out / p.scale
        out = super().predicate(p)
        if self.semantics is not EXACT:  # smooth stacks operands: full batch needed
            return np.broadcast_to(out, (self.batch, self.length))
        return out if out.shape[0] == self.batch else out[:1]


def _inradius(region: ir.Region) -> float:
    """Largest value of min_f (b_f - n_f . q) over q: the region's Chebyshev radius [m]."""
    if isinstance(region.shape, ir.Box):
        return 0.5 * float(np.min(np.subtract(region.shape.hi, region.shape.lo)))
    normals, offsets = shape_faces(region.shape)
    norms = np.linalg.norm(normals, axis=1)
    return deepest_margin(normals / norms[:, None], offsets / norms)


class _BoundEvaluator(_Evaluator):
    """Exact-robustness walk on per-time lower (``upper=False``) or upper bounds of the
    atoms over all poses of the ``uncertain`` frames (see module docstring)."""

    def __init__(self, signals, regions, frames, uncertain: set[str], upper: bool):
        super().__init__(signals, regions, frames, EXACT)
        self.uncertain = uncertain
        self.upper = upper
        self.other: _BoundEvaluator | None = None

    def formula(self, f: ir.Formula) -> np.ndarray:
        if isinstance(f, ir.Not):
            assert self.other is not None
            return -self.other.formula(f.arg)
        if isinstance(f, ir.Implies):
            assert self.other is not None
            return np.maximum(-self.other.formula(f.lhs), self.formula(f.rhs))
        return super().formula(f)

    def predicate(self, p: ir.Predicate) -> np.ndarray:
        if isinstance(p, ir.InRegion) and self.regions[p.region].frame in self.uncertain:
            value = _inradius(self.regions[p.region]) / p.scale if self.upper else -math.inf
            return np.full((self.batch, self.length), value)
        return super().predicate(p)


def robustness_support(
    mission: Mission,
    trajectory,
    uncertain_frames: Sequence[str],
    formula: ir.Formula | None = None,
) -> tuple[float, float]:
    """Sound a-priori ``(rho_min, rho_max)`` of the exact robustness of ``trajectory`` over
    every pose of ``uncertain_frames`` (module docstring); entries may be infinite."""
    values = _signals(mission, trajectory)
    formula = formula if formula is not None else mission.formula
    length = next(iter(values.values())).shape[2]
    pad = max(0, formula_horizon(formula, 1.0) - (length - 1))
    padded = {k: _hold(v, pad) for k, v in values.items()}
    regions = mission.regions
    frames = mission.frame_poses()
    lower = _BoundEvaluator(padded, regions, frames, set(uncertain_frames), upper=False)
    upper = _BoundEvaluator(padded, regions, frames, set(uncertain_frames), upper=True)
    lower.other, upper.other = upper, lower
    return float(lower.formula(formula)[0, 0]), float(upper.formula(formula)[0, 0])


# ---------------------------------------------------------------------------- analysis


@dataclass
class RiskResult:
    """Outcome of `analyse_risk`.

    Attributes:
        table: one row per level, semantics and beta (the ``risk.parquet`` table).
        samples: one row per level and realisation (the ``samples.parquet`` table):
            level, sample, robustness, optionally smooth_robustness and margin_<name>,
            and the sampled pose of each uncertain frame (<frame>_x/_y/_z [m],
            <frame>_roll/_pitch/_yaw [rad]).
        levels: the levels analysed.
    """

    table: pd.DataFrame
    samples: pd.DataFrame
    levels: tuple[RiskLevel, ...] = field(default_factory=tuple)


def _level_uncertainty_columns(level: RiskLevel) -> dict[str, float | str]:
    columns: dict[str, float | str] = {}
    for u in level.uncertainties:
        for key, values in (("position_mean", u.position_mean),
                            ("position_variance", u.position_variance),
                            ("rpy_mean", u.rpy_mean), ("rpy_variance", u.rpy_variance)):
            names = "xyz" if key.startswith("position") else ("roll", "pitch", "yaw")
            for axis, value in zip(names, values, strict=True):
                columns[f"{u.frame}_{key}_{axis}"] = float(value)
    columns["uncertainty"] = json.dumps(
        [{"frame": u.frame, "position_mean_m": list(u.position_mean),
          "position_variance_m2": list(u.position_variance),
          "rpy_mean_rad": list(u.rpy_mean), "rpy_variance_rad2": list(u.rpy_variance)}
         for u in level.uncertainties])
    return columns


def _definition_margins(
    mission: Mission, trajectory, poses: Mapping[str, FramePose], values
) -> dict[str, np.ndarray]:
    """Per-realisation margin of each named predicate: its minimum over the times the
    *nominal* plan's witness needs it (`compiler.margins`), +inf where never needed."""
    step = mission.step
    spec = intervals_to_steps(mission.source.spec, step)
    masks = witness_masks(spec, {k: v[:, :1] for k, v in values.items()}, mission.regions,
                          mission.frame_poses())
    K = next(iter(poses.values())).position.shape[0]
    out: dict[str, np.ndarray] = {}
    for definition in mission.definitions:
        formula = intervals_to_steps(definition.formula, step)
        mask = masks.get(formula)
        if mask is None or not mask.any():
            out[definition.name] = np.full(K, np.inf)
            continue
        traces = batch_robustness(mission, trajectory, poses, formula=formula, trace=True,
                                  signals=values)
        out[definition.name] = traces[:, mask].min(axis=1)
    return out


def analyse_risk(
    mission: Mission,
    trajectory,
    samples: int = 15000,
    seed: int = 0,
    betas: Sequence[float] = (0.7, 0.8, 0.9),
    delta: float = 0.01,
    levels: Sequence[RiskLevel] | None = None,
    smooth: bool = False,
    margins: bool = False,
    target: float = 0.8,
    plan_id: str | None = None,
) -> RiskResult:
    """Risk of ``mission`` failing on the fixed ``trajectory`` under pose uncertainty.

    Args:
        mission: a loaded mission.
        trajectory: one trajectory (DataFrame, pyarrow Table or dict of 1-D arrays).
        samples: K realisations per level (positive integer).
        seed: seed of ``numpy.random.default_rng``; level i uses the i-th child of
            ``SeedSequence(seed)`` so levels are independent and reproducible.
        betas: risk levels in (0, 1).
        delta: failure probability of the confidence statements, in (0, 1).
        levels: uncertainty levels; default: one level "declared" with the mission's
            ``uncertainty`` declarations.
        smooth: also evaluate the smooth robustness (parameter: the plan's ``smoothing``)
            and add its rows (``semantics = "smooth"``) to the table.
        margins: add each named predicate's per-realisation margin to ``samples``.
        target: success probability to certify at confidence 1 - delta (one-sided
            Clopper-Pearson lower bound of P(robustness > 0) >= target).
        plan_id: identifier of the plan; default: a hash of the trajectory's content.

    Raises:
        ValueError: bad arguments, no uncertainty to sample, or an unknown frame.
    """
    if isinstance(samples, bool) or not isinstance(samples, int | np.integer) or samples < 1:
        raise ValueError(f"samples must be a positive integer, got {samples!r}")
    if not 0.0 <= float(target) <= 1.0:
        raise ValueError(f"target must be a probability in [0, 1], got {target!r}")
    if levels is None:
        if not mission.uncertainties:
            raise ValueError("the mission declares no uncertainty; give levels or --cov")
        levels = (RiskLevel("declared", tuple(mission.uncertainties)),)
    levels = tuple(levels)
    if not levels:
        raise ValueError("levels is empty")
    frame_names = set(mission.frames)
    for level in levels:
        for u in level.uncertainties:
            if u.frame not in frame_names:
                raise ValueError(f"level '{level.name}': the mission has no frame '{u.frame}'")
    frame_df = trajectory if isinstance(trajectory, pd.DataFrame) else pd.DataFrame(
        {k: np.asarray(v) for k, v in dict(trajectory).items()}
        if isinstance(trajectory, Mapping) else trajectory.to_pandas())
    plan_id = plan_id or trajectory_plan_id(frame_df)
    values = _signals(mission, trajectory)
    smooth_sem = SmoothSemantics(mission.plan.smoothing) if smooth else None

    children = np.random.SeedSequence(seed).spawn(len(levels))
    rows: list[dict] = []
    sample_tables: list[pd.DataFrame] = []
    for level, child in zip(levels, children, strict=True):
        rng = np.random.default_rng(child)
        poses = {u.frame: sample_frame_poses(u, int(samples), rng) for u in level.uncertainties}
        rho = batch_robustness(mission, trajectory, poses, signals=values)
        support = robustness_support(mission, trajectory, list(poses))
        table = {"level": level.name, "sample": np.arange(samples), "robustness": rho}
        kinds: list[tuple[str, np.ndarray, tuple[float, float]]] = [("exact", rho, support)]
        if smooth_sem is not None:
            rho_s = batch_robustness(mission, trajectory, poses, semantics=smooth_sem,
                                     signals=values)
            table["smooth_robustness"] = rho_s
            kinds.append(("smooth", rho_s, (-math.inf, support[1])))
        if margins:
            for name, margin in _definition_margins(mission, trajectory, poses, values).items():
                table[f"margin_{name}"] = margin
        for frame, pose in poses.items():
            rpy = _sample_rpy(pose)
            for i, axis in enumerate("xyz"):
                table[f"{frame}_{axis}"] = pose.position[:, i]
            for i, angle in enumerate(("roll", "pitch", "yaw")):
                table[f"{frame}_{angle}"] = rpy[:, i]
        sample_tables.append(pd.DataFrame(table))
        common = {"level": level.name, "K": int(samples), "delta": float(delta),
                  "seed": int(seed), "mission": mission.name,
                  "mission_hash": mission.content_hash, "plan_id": plan_id,
                  **_level_uncertainty_columns(level)}
        for kind, values_k, (rho_min, rho_max) in kinds:
            rows += _rows(kind, values_k, rho_min, rho_max, betas, delta, target, common)
    return RiskResult(pd.DataFrame(rows), pd.concat(sample_tables, ignore_index=True), levels)


def cvar_lower_bound(losses: np.ndarray, beta: float, epsilon: float, z_min: float) -> float:
    """Lower confidence bound of ``CVaR_beta(Z)`` that needs only ``z_min <= Z``.

    The exact CVaR of the DKW band's highest CDF (mass ``epsilon`` moved from the largest
    samples to ``z_min``), as `risk_measures.conditional_value_at_risk_bounds` computes it,
    by the quantile integral ``CVaR = (1/(1-beta)) int_beta^1 q(u) du`` in O(K log K).
    """
    z = np.sort(np.asarray(losses, dtype=float))
    if z[0] < z_min:
        raise ValueError("samples lie below the declared support")
    K = z.size
    eps = min(float(epsilon), 1.0)
    starts = eps + np.arange(K) / K
    ends = np.minimum(starts + 1.0 / K, 1.0)
    overlap = np.clip(ends - np.maximum(starts, beta), 0.0, None)
    atom = max(0.0, eps - beta)
    return float((atom * z_min + np.dot(overlap, z)) / (1.0 - beta))


def _rows(kind: str, rho: np.ndarray, rho_min: float, rho_max: float,
          betas: Sequence[float], delta: float, target: float, common: dict) -> list[dict]:
    finite = bool(np.all(np.isfinite(rho)))
    if not finite:
        raise ValueError(f"{kind} robustness is not finite on some realisation")
    both = math.isfinite(rho_min) and math.isfinite(rho_max)
    table = risk_table(rho, betas, delta, support=(rho_min, rho_max) if both else None)
    p_viol, v_lo, v_hi = violation_probability(rho, delta)
    K = rho.size
    successes = int(np.count_nonzero(rho > 0.0))
    success_lower = _clopper_pearson_lower(successes, K, delta)
    certified = success_lower >= target
    out = []
    for row in table:
        cvar_lower, cvar_upper = row.cvar_lower, row.cvar_upper
        if not both:
            cvar_upper = math.inf if not math.isfinite(rho_min) else math.nan
            if math.isfinite(rho_max):
                # the lower CVaR bound needs only z_min = -rho_max (module docstring)
                cvar_lower = cvar_lower_bound(-rho, row.beta, row.epsilon, -rho_max)
            else:
                cvar_lower = -math.inf
        out.append({
            **common, "semantics": kind, "beta": row.beta, "epsilon": row.epsilon,
            "var": row.var, "var_lower": row.var_lower, "var_upper": row.var_upper,
            "cvar": row.cvar, "cvar_lower": cvar_lower, "cvar_upper": cvar_upper,
            "robustness_at_least": row.robustness_at_least,
            "robustness_at_least_certified": row.robustness_at_least_certified,
            "robustness_at_least_lower": -row.var_upper,
            "robustness_at_least_upper": -row.var_lower,
            "robustness_tail_mean": -row.cvar,
            "robustness_tail_mean_lower": -cvar_upper,
            "robustness_tail_mean_upper": -cvar_lower,
            "support_rho_min": rho_min, "support_rho_max": rho_max,
            "mean": row.mean, "std": row.std,
            "violation_probability": p_viol, "violation_lower": v_lo, "violation_upper": v_hi,
            "success_probability": successes / K, "success_lower_bound": success_lower,
            "target": float(target), "certified": bool(certified),
            "verdict": (f"success >= {100 * target:g} % certified at "
                        f"{100 * (1 - delta):g} % confidence: {'yes' if certified else 'no'}"),
        })
    return out


def with_position_variance(
    uncertainty: ir.FrameUncertainty, variance: Sequence[float]
) -> ir.FrameUncertainty:
    """``uncertainty`` with its position variance [m^2] replaced."""
    return replace(uncertainty, position_variance=tuple(float(v) for v in variance))
