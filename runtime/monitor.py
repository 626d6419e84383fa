"""The event monitor and the critical margin rho_hat_crit: every T_e it compares the measured
position with the active reference, evaluates rho_hat_crit (the exact robustness of the
mission's ``critical`` formula) at the measured and at the predicted state, and triggers a
recovery. Why rho_hat_crit differs from the paper's literal surrogate, and the predicted
margin, are explained in ``docs/runtime.md``.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.geometry import FramePose, region_faces
from stlmission.runtime.config import MonitorConfig

__all__ = ["Check", "CriticalSet", "CriticalTerm", "Monitor"]

LOG = logging.getLogger("stlmission.runtime.monitor")
PREDICTION_SAMPLES = 9  # points of the predicted path checked, evenly in (0, lookahead]


@dataclass(frozen=True)
class CriticalTerm:
    """One critical predicate: ``position in region`` (inside=True) or ``outside``."""

    region: ir.Region
    inside: bool
    scale: float


class CriticalSet:
    """The critical predicates of a mission as half-space faces (see the module docstring).

    Args:
        terms: The predicates.
    """

    def __init__(self, terms: list[CriticalTerm]):
        if not terms:
            raise ValueError("the mission's critical formula has no region predicates")
        self.terms = terms

    @classmethod
    def from_mission(cls, mission: CompiledMission) -> CriticalSet:
        """From ``mission.critical`` (normalised).

        Raises:
            ValueError: The mission has no ``critical :=`` formula, or it is not a
                conjunction of ``position in/outside R`` predicates.
        """
        formula = mission.critical
        if formula is None:
            raise ValueError(f"{mission.path}: the mission declares no 'critical :=' formula, "
                             "which the replanner needs")
        regions = mission.regions
        terms: list[CriticalTerm] = []

        def visit(f: ir.Formula) -> None:
            if isinstance(f, ir.And):
                for arg in f.args:
                    visit(arg)
            elif isinstance(f, ir.Always):
                visit(f.arg)
            elif isinstance(f, ir.TrueF):
                return
            elif isinstance(f, ir.InRegion) and _is_position(f.expr):
                terms.append(CriticalTerm(regions[f.region], True, f.scale))
            elif (isinstance(f, ir.Not) and isinstance(f.arg, ir.InRegion)
                  and _is_position(f.arg.expr)):
                terms.append(CriticalTerm(regions[f.arg.region], False, f.arg.scale))
            else:
                raise ValueError(
                    f"{mission.path}: critical: the replanner supports conjunctions of "
                    f"'position in R' and 'position outside R' only, got {type(f).__name__}")

        visit(formula)
        return cls(terms)

    def faces(self, frames: Mapping[str, FramePose]) -> list[tuple[np.ndarray, np.ndarray]]:
        """World faces (normals (F, 3), offsets (F,)) of every term at the given frame poses."""
        return [region_faces(term.region, frames) for term in self.terms]

    def term_margins(self, position: np.ndarray, frames: Mapping[str, FramePose]) -> np.ndarray:
        """Margin of each term [scaled units]: inside ``min_j (b_j - a_j.p)``, outside
        ``max_j (a_j.p - b_j)``."""
        out = np.empty(len(self.terms))
        for i, (term, (normals, offsets)) in enumerate(
                zip(self.terms, self.faces(frames), strict=True)):
            slack = offsets - normals @ position
            out[i] = (slack.min() if term.inside else (-slack).max()) / term.scale
        return out

    def margin(self, position: np.ndarray, frames: Mapping[str, FramePose]) -> float:
        """rho_hat_crit at ``position`` [m]: the min over the terms."""
        return float(self.term_margins(np.asarray(position, dtype=float), frames).min())

    def margins_along(self, positions: np.ndarray, frames: Mapping[str, FramePose]
                      ) -> np.ndarray:
        """rho_hat_crit at each row of ``positions`` (K, 3)."""
        return np.array([self.margin(p, frames) for p in positions])

    def linear_rows(self, points: np.ndarray, frames: Mapping[str, FramePose]
                    ) -> tuple[np.ndarray, np.ndarray]:
        """The margin as affine rows ``c . p + d`` with the discrete choice fixed: every
        face of an inside region, and for an avoided region the one face that ``points``
        (one point (3,) or a few (M, 3)) are together farthest beyond (max over faces of
        the min over the points of the separation).

        Returns:
            C (R, 3), d (R,); ``C q + d >= kappa`` at a point q implies rho_hat(q) >= kappa.
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        rows_c, rows_d = [], []
        for term, (normals, offsets) in zip(self.terms, self.faces(frames), strict=True):
            if term.inside:
                rows_c.append(-normals / term.scale)
                rows_d.append(offsets / term.scale)
            else:
                separation = points @ normals.T - offsets  # (M, F)
                j = int(np.argmax(separation.min(axis=0)))
                rows_c.append(normals[j:j + 1] / term.scale)
                rows_d.append(-offsets[j:j + 1] / term.scale)
        return np.vstack(rows_c), np.concatenate(rows_d)

    def row_count(self) -> int:
        """Number of rows `linear_rows` returns (fixed per mission)."""
        return sum(
            (len(_face_count(t.region)) if t.inside else 1) for t in self.terms)


def _face_count(region: ir.Region) -> list[int]:
    if isinstance(region.shape, ir.Box):
        return list(range(6))
    return list(range(len(region.shape.offsets)))


def _is_position(expr: ir.Expr) -> bool:
    return isinstance(expr, ir.SignalRef) and expr.name == "position" and expr.component is None


@dataclass(frozen=True)
class Check:
    """One monitor check at ``time`` [s]: deviation [m], rho_hat [m], and whether and why it
    triggered (``reason`` is "deviation", "robustness", "deviation+robustness" or "")."""

    time: float
    deviation: float
    rho_hat: float
    triggered: bool
    reason: str


class Monitor:
    """Checks the trigger condition (see the module docstring).

    Args:
        critical: The critical predicates.
        config: zeta [m], T_e [s], kappa_crit [m].
    """

    def __init__(self, critical: CriticalSet, config: MonitorConfig):
        self.critical = critical
        self.config = config

    def prediction_offsets(self) -> np.ndarray:
        """The look-ahead times s [s] of the predicted path (empty when tau = 0)."""
        tau = self.config.lookahead
        if tau <= 0:
            return np.zeros(0)
        return tau * np.arange(1, PREDICTION_SAMPLES + 1) / PREDICTION_SAMPLES

    def predicted_position(self, position: np.ndarray, velocity: np.ndarray,
                           reference: np.ndarray, reference_velocity: np.ndarray,
                           reference_ahead: np.ndarray) -> np.ndarray | None:
        """The predicted path p*(t + s) + e + s de/dt [m] (module docstring), one row per
        s of `prediction_offsets` (``reference_ahead`` holds p*(t + s) row by row); None
        when tau = 0."""
        offsets = self.prediction_offsets()
        if offsets.size == 0:
            return None
        return (np.asarray(reference_ahead) + (position - reference)
                + offsets[:, None] * (velocity - reference_velocity))

    def check(self, time: float, position: np.ndarray, reference_position: np.ndarray,
              frames: Mapping[str, FramePose], predicted_position: np.ndarray | None = None
              ) -> Check:
        """Evaluates the trigger at ``time`` [s] for the measured and reference positions [m]
        and, when given, the predicted path (rows of positions [m], `predicted_position`)."""
        deviation = float(np.linalg.norm(np.asarray(position) - np.asarray(reference_position)))
        rho = self.critical.margin(position, frames)
        reasons = []
        if deviation > self.config.zeta:
            reasons.append("deviation")
        if rho < self.config.kappa_crit:
            reasons.append("robustness")
        elif (predicted_position is not None
              and self.critical.margins_along(predicted_position, frames).min()
              < self.config.kappa_crit):
            reasons.append("predicted")
        check = Check(time, deviation, rho, bool(reasons), "+".join(reasons))
        if check.triggered:
            LOG.info("t=%.2f s: trigger (%s): deviation %.3f m, rho_hat_crit %.3f",
                     time, check.reason, deviation, rho)
        return check
