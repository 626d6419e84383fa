"""The event monitor and the critical margin rho_hat_crit: every T_e it compares the measured
position with the active reference, evaluates rho_hat_crit (the exact robustness of the
mission's ``critical`` formula) at the measured and at the predicted state, and triggers a
recovery. Why rho_hat_crit differs from the paper's literal surrogate, and the predicted
margin, are explained in ``docs/runtime.md``. A critical term on a frame of the vehicle
(``tool.position outside behind``) is evaluated at the measured attitude where the caller
gives it, else bounded over every attitude (docs/language.md, "Frames of the vehicle").
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.geometry import FramePose, region_faces
from stlmission.compiler.vehicles.kinematics import rotation_matrices
from stlmission.runtime.config import MonitorConfig

__all__ = ["Check", "CriticalSet", "CriticalTerm", "Monitor"]

LOG = logging.getLogger("stlmission.runtime.monitor")
PREDICTION_SAMPLES = 9  # points of the predicted path checked, evenly in (0, lookahead]


@dataclass(frozen=True)
class CriticalTerm:
    """One critical predicate: ``position in region`` (inside=True) or ``outside``, of the
    centre of mass, or of a frame of the vehicle (``tool.position``) at ``offset`` [m] from
    the CoM in body axes."""

    region: ir.Region
    inside: bool
    scale: float
    offset: tuple[float, float, float] | None = None

    def point(self, position: np.ndarray, rotation: np.ndarray | None) -> np.ndarray:
        """Where the term's point is [m] for the CoM at ``position`` (rows (M, 3) or one
        (3,)) and the body's rotation (3, 3), None when unknown (then the CoM)."""
        if self.offset is None or rotation is None:
            return position
        return position + rotation @ np.asarray(self.offset)

    def unknown_attitude_slack(self, rotation: np.ndarray | None) -> float:
        """What the margin [m] loses when the attitude is unknown: the point is somewhere
        within |offset| of the CoM, and a face's signed distance is 1-Lipschitz."""
        if self.offset is None or rotation is not None:
            return 0.0
        return float(np.linalg.norm(self.offset))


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
        for f in conjuncts(formula):
            if isinstance(f, ir.InRegion) and _is_position(f.expr):
                terms.append(CriticalTerm(regions[f.region], True, f.scale,
                                          _offset(f.expr)))
            elif (isinstance(f, ir.Not) and isinstance(f.arg, ir.InRegion)
                  and _is_position(f.arg.expr)):
                terms.append(CriticalTerm(regions[f.arg.region], False, f.arg.scale,
                                          _offset(f.arg.expr)))
            else:
                raise ValueError(
                    f"{mission.path}: critical: the replanner supports conjunctions of "
                    f"'position in R' and 'position outside R' (of the CoM or a frame of "
                    f"the vehicle) only, got {type(f).__name__}")
        return cls(terms)

    def faces(self, frames: Mapping[str, FramePose]) -> list[tuple[np.ndarray, np.ndarray]]:
        """World faces (normals (F, 3), offsets (F,)) of every term at the given frame poses."""
        return [region_faces(term.region, frames) for term in self.terms]

    def term_margins(self, position: np.ndarray, frames: Mapping[str, FramePose],
                     euler: np.ndarray | None = None) -> np.ndarray:
        """Margin of each term [scaled units] at its point q: inside ``min_j (b_j - a_j.q)``,
        outside ``max_j (a_j.q - b_j)``. A frame's point q = p + R(euler) offset needs the
        attitude ``euler`` (roll, pitch, yaw) [rad]; without it the margin is the CoM's less
        |offset|, a lower bound whatever the attitude."""
        rotation = _rotation(euler)
        out = np.empty(len(self.terms))
        for i, (term, (normals, offsets)) in enumerate(
                zip(self.terms, self.faces(frames), strict=True)):
            slack = offsets - normals @ term.point(position, rotation)
            margin = slack.min() if term.inside else (-slack).max()
            out[i] = (margin - term.unknown_attitude_slack(rotation)) / term.scale
        return out

    def margin(self, position: np.ndarray, frames: Mapping[str, FramePose],
               euler: np.ndarray | None = None) -> float:
        """rho_hat_crit at ``position`` [m] (and attitude ``euler`` [rad], `term_margins`):
        the min over the terms."""
        return float(self.term_margins(np.asarray(position, dtype=float), frames,
                                       euler).min())

    def margins_along(self, positions: np.ndarray, frames: Mapping[str, FramePose],
                      euler: np.ndarray | None = None) -> np.ndarray:
        """rho_hat_crit at each row of ``positions`` (K, 3), at the attitude ``euler``
        [rad] (one for every row) or, None, any attitude (`term_margins`)."""
        return np.array([self.margin(p, frames, euler) for p in positions])

    def has_frame_terms(self) -> bool:
        """Whether a term is about a frame of the vehicle (its margin reads the attitude)."""
        return any(term.offset is not None for term in self.terms)

    def linear_rows(self, points: np.ndarray, frames: Mapping[str, FramePose],
                    euler: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The margin as affine rows ``c . p + d`` in the CoM position p with the discrete
        choice fixed: every face of an inside region, and for an avoided region the one
        face that ``points`` (CoM positions, one (3,) or a few (M, 3)) are together farthest
        beyond (max over faces of the min over the points of the separation). A frame's
        term is affine in p at a fixed attitude ``euler`` [rad] (q = p + R offset); None
        takes the bound over every attitude (`term_margins`).

        Returns:
            C (R, 3), d (R,); ``C q + d >= kappa`` at a point q implies rho_hat(q) >= kappa.
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        rotation = _rotation(euler)
        rows_c, rows_d = [], []
        for term, (normals, offsets) in zip(self.terms, self.faces(frames), strict=True):
            shift = term.point(np.zeros(3), rotation)  # q - p
            loss = term.unknown_attitude_slack(rotation)
            if term.inside:
                rows_c.append(-normals / term.scale)
                rows_d.append((offsets - normals @ shift - loss) / term.scale)
            else:
                separation = (points + shift) @ normals.T - offsets  # (M, F)
                j = int(np.argmax(separation.min(axis=0)))
                rows_c.append(normals[j:j + 1] / term.scale)
                rows_d.append((normals[j:j + 1] @ shift - offsets[j:j + 1] - loss)
                              / term.scale)
        return np.vstack(rows_c), np.concatenate(rows_d)

    def row_count(self) -> int:
        """Number of rows `linear_rows` returns (fixed per mission)."""
        return sum(
            (len(_face_count(t.region)) if t.inside else 1) for t in self.terms)


def _face_count(region: ir.Region) -> list[int]:
    if isinstance(region.shape, ir.Box):
        return list(range(6))
    return list(range(len(region.shape.offsets)))


def conjuncts(formula: ir.Formula) -> list[ir.Formula]:
    """The terms of a conjunction, through ``and`` and ``always`` (``true`` dropped): a
    critical formula's predicates, in order."""
    if isinstance(formula, ir.And):
        return [term for arg in formula.args for term in conjuncts(arg)]
    if isinstance(formula, ir.Always):
        return conjuncts(formula.arg)
    return [] if isinstance(formula, ir.TrueF) else [formula]


def _is_position(expr: ir.Expr) -> bool:
    """The whole position of the CoM or of a frame of the vehicle."""
    return isinstance(expr, ir.SignalRef) and expr.name == "position" and expr.component is None


def _offset(expr: ir.SignalRef) -> tuple[float, float, float] | None:
    return None if expr.frame is None else expr.frame.offset


def _rotation(euler: np.ndarray | None) -> np.ndarray | None:
    """R(eta) (body to world) of roll, pitch, yaw [rad], None for None."""
    if euler is None:
        return None
    return rotation_matrices(np.asarray(euler, dtype=float)[0:3])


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
              frames: Mapping[str, FramePose], predicted_position: np.ndarray | None = None,
              euler: np.ndarray | None = None) -> Check:
        """Evaluates the trigger at ``time`` [s] for the measured and reference positions [m]
        and, when given, the predicted path (rows of positions [m], `predicted_position`).
        ``euler``: the measured attitude (roll, pitch, yaw) [rad], which the terms on a frame
        of the vehicle read (the predicted path keeps it); None bounds them over every
        attitude (`CriticalSet.term_margins`)."""
        deviation = float(np.linalg.norm(np.asarray(position) - np.asarray(reference_position)))
        rho = self.critical.margin(position, frames, euler)
        reasons = []
        if deviation > self.config.zeta:
            reasons.append("deviation")
        if rho < self.config.kappa_crit:
            reasons.append("robustness")
        elif (predicted_position is not None
              and self.critical.margins_along(predicted_position, frames, euler).min()
              < self.config.kappa_crit):
            reasons.append("predicted")
        check = Check(time, deviation, rho, bool(reasons), "+".join(reasons))
        if check.triggered:
            LOG.info("t=%.2f s: trigger (%s): deviation %.3f m, rho_hat_crit %.3f",
                     time, check.reason, deviation, rho)
        return check
