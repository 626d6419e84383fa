"""The flight table's rows (flight.parquet) for many control periods at once: the flown
state, the active reference, the nominal position, rho_hat_crit, the deviation, the
disturbance force, the frames' true poses and the reference's kind, as `flight_summary.
flight_columns` orders them.

The frames' poses change only while a worker moves, so each distinct pose is computed once
(`Disturbances.frame_poses`) and rho_hat_crit evaluated on all its rows together
(`FacedCriticalSet.margins_along`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.runtime.critical_faces import FacedCriticalSet
from stlmission.runtime.disturbances import Disturbances
from stlmission.runtime.envelope import Envelope
from stlmission.runtime.flight_summary import pose_columns
from stlmission.runtime.joint_reference import JointReference, joint_columns
from stlmission.runtime.reference import Reference, ReferenceSamples

__all__ = ["arm_columns", "first_violation", "flight_rows"]


def _worker_fractions(disturbances: Disturbances, times: np.ndarray) -> np.ndarray:
    """How far each worker move has got at each time (M, moves), `WorkerMove.fraction`."""
    columns = []
    for move in disturbances.workers:
        if move.duration <= 0.0:
            columns.append(np.where(times < move.start, 0.0, 1.0))
        else:
            columns.append(np.where(times < move.start, 0.0,
                                    np.minimum(1.0, (times - move.start) / move.duration)))
    return np.column_stack(columns) if columns else np.zeros((times.size, 0))


def flight_rows(times: np.ndarray, states: np.ndarray, samples: ReferenceSamples,
                forces: np.ndarray, reference: Reference, critical: FacedCriticalSet,
                disturbances: Disturbances, nominal_frames: Mapping[str, FramePose],
                mission: CompiledMission) -> np.ndarray:
    """The rows (M, columns) of the periods starting at ``times`` [s] (M,), flown
    ``states`` (M, nx), reference ``samples`` and disturbance ``forces`` [N] (M, 3)."""
    nominal_p = (samples.states[:, 0:3] if not reference.segments  # the same samples
                 else reference.nominal.sample_many(times)[0][:, 0:3])
    deviation = np.linalg.norm(states[:, 0:3] - samples.states[:, 0:3], axis=1)
    rho = np.empty(times.size)
    poses = np.empty((times.size, 4 * len(mission.frames)))
    fractions = _worker_fractions(disturbances, times)
    if fractions.shape[1]:
        _, first, group = np.unique(fractions, axis=0, return_index=True,
                                    return_inverse=True)
    else:  # no worker moves: one pose throughout
        first, group = np.zeros(1, dtype=int), np.zeros(times.size, dtype=int)
    for g, row in enumerate(first):
        frames = disturbances.frame_poses(float(times[row]), nominal_frames)
        rows = group.ravel() == g
        rho[rows] = critical.margins_along(states[rows, 0:3], frames, states[rows, 3:6])
        poses[rows] = pose_columns(frames, mission)
    return np.column_stack([times, states, samples.states, nominal_p, rho, deviation, forces,
                            poses, samples.kind])


def first_violation(envelope: Envelope, states: np.ndarray) -> tuple[int, str] | None:
    """The first row of ``states`` (M, nx) outside the envelope and why
    (`Envelope.violation`), or None. A vectorised screen with some slack picks the rows
    `Envelope.violation` then decides, so the answer is its own."""
    finite = np.isfinite(states).all(axis=1)
    with np.errstate(invalid="ignore", over="ignore"):
        p = states[:, 0:3]
        outside = (p < np.array(envelope.lo) - 1e-9).any(axis=1) | (
            p > np.array(envelope.hi) + 1e-9).any(axis=1)
        fast = np.linalg.norm(states[:, 6:9], axis=1) > envelope.speed - 1e-9
        spinning = np.linalg.norm(states[:, 9:12], axis=1) > envelope.rate - 1e-9
        level = np.cos(states[:, 3]) * np.cos(states[:, 4])
        tilted = level < np.cos(min(envelope.tilt, np.pi)) + 1e-9
        slack = 1e-6 * max(1.0, abs(envelope.force_max))
        xi = states[:, 12:]
        rotors = (xi.min(axis=1) < envelope.force_min - slack + 1e-9) | (
            xi.max(axis=1) > envelope.force_max + slack - 1e-9)
    for row in np.flatnonzero(~finite | outside | fast | spinning | tilted | rotors):
        why = envelope.violation(states[row])
        if why is not None:
            return int(row), why
    return None


def arm_columns(table: pd.DataFrame, arm_rows: list[np.ndarray], joints: JointReference
                ) -> pd.DataFrame:
    """flight.parquet of an articulated vehicle: ``table`` (the base's columns) with the
    arm's at each recorded time: ``q_<joint>`` [rad], ``qd_<joint>`` [rad/s] at the period's
    start, ``tau_<joint>`` [N m] the torque applied over it (after saturation), and the
    reference's ``ref_q_``, ``ref_qd_``, ``ref_tau_``. ``arm_rows`` are `ArmStepper`'s,
    one per flown period (t, q, q_dot, torque)."""
    columns = joint_columns(joints.joints)
    if not len(table):
        return table.assign(**{c: np.zeros(0) for c in [*columns, *(f"ref_{c}" for c in columns)]})
    rows = np.array(arm_rows)
    t = table["t"].to_numpy()
    # the table's times are period starts of the same clock: found exactly
    index = np.searchsorted(rows[:, 0], t)
    if index.max() >= len(rows) or not np.array_equal(rows[index, 0], t):
        raise ValueError("the arm's rows do not cover the flight table's times")
    reference = joints.sample_many(t)
    flown = dict(zip(columns, rows[index, 1:].T, strict=True))
    planned = np.hstack([reference.q, reference.qd, reference.tau])
    return table.assign(**flown, **{f"ref_{c}": planned[:, i] for i, c in enumerate(columns)})
