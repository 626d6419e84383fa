"""The arm's reference from a plan: the joint angles, rates and torques of an articulated
vehicle's trajectory table (columns ``q_<joint>`` [rad], ``qd_<joint>`` [rad/s],
``tau_<joint>`` [N m]): angles and rates interpolated linearly in time like
`reference.Trajectory`, torques held over each interval ``[t_k, t_k+1)`` (the planner's
torques that give its commanded accelerations at t_k; the last row is 0 and unused).
Before the first sample it holds the first; past the last it holds the last angles at
rest (zero rates) and says so (``resting``), since the plan's torques need not hold the arm
still there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = ["JointReference", "JointSamples", "joint_columns"]


def joint_columns(joints: tuple[str, ...] | list[str]) -> list[str]:
    """The trajectory table's joint columns: every ``q_<joint>``, then ``qd_``, ``tau_``."""
    return ([f"q_{name}" for name in joints] + [f"qd_{name}" for name in joints]
            + [f"tau_{name}" for name in joints])


@dataclass(frozen=True)
class JointSamples:
    """The reference at M times: angles ``q`` [rad], rates ``qd`` [rad/s], torques
    ``tau`` [N m] (each (M, n_j)) and ``resting`` (M,): past the plan's end."""

    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    resting: np.ndarray


@dataclass(frozen=True)
class JointReference:
    """Samples ``times`` (K,) [s] of ``q``, ``qd``, ``tau`` (K, n_j) of the joints
    ``joints`` (in the vehicle's order)."""

    joints: tuple[str, ...]
    times: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray

    @classmethod
    def from_table(cls, table: pd.DataFrame, joints: tuple[str, ...],
                   source: str = "the plan's trajectory table") -> JointReference:
        """From a trajectory table with the joint columns of `joint_columns` (``t`` [s],
        ``q_`` [rad], ``qd_`` [rad/s], ``tau_`` [N m]); ``source`` names the table in
        errors.

        Raises:
            ValueError: A column is missing or a value is not finite; the message names
                ``source``, the column and the row (counted from 1, as docs/cli.md
                counts a trajectory's rows) with its t.
        """
        columns = joint_columns(joints)
        missing = [c for c in ["t", *columns] if c not in table.columns]
        if missing:
            raise ValueError(f"{source}: the trajectory has no column "
                             f"{', '.join(repr(c) for c in missing)} (the arm's joints "
                             f"{', '.join(joints)})")
        names = ["t", *columns]
        try:
            values = table[names].to_numpy(dtype=float)
        except (TypeError, ValueError):
            column = next((c for c in names if not pd.api.types.is_numeric_dtype(table[c])),
                          None)
            which = f"column '{column}'" if column is not None else "a joint column"
            raise ValueError(f"{source}: {which} holds something other than numbers"
                             ) from None
        bad = ~np.isfinite(values)
        if bad.any():
            row, index = (int(i) for i in np.argwhere(bad)[0])
            value = values[row, index]
            where = (f"row {row + 1}" if index == 0 or not np.isfinite(values[row, 0])
                     else f"row {row + 1} (t = {values[row, 0]:g} s)")
            shown = "empty or NaN" if np.isnan(value) else f"{value:g}"
            raise ValueError(f"{source}: {where}: column '{names[index]}' is {shown}; a "
                             "trajectory's values must be finite numbers")
        n = len(joints)
        return cls(tuple(joints), values[:, 0], values[:, 1:1 + n], values[:, 1 + n:1 + 2 * n],
                   values[:, 1 + 2 * n:])

    def switched(self, plan: JointReference, t0: float) -> JointReference:
        """This reference before ``t0`` [s], ``plan``'s (a mission re-plan's) from ``t0`` on,
        as `reference.Reference.switch_nominal` splices the base's."""
        before, after = self.times < t0 - 1e-9, plan.times >= t0 - 1e-9
        return JointReference(self.joints, np.concatenate([self.times[before],
                                                           plan.times[after]]),
                              *(np.vstack([old[before], new[after]]) for old, new in (
                                  (self.q, plan.q), (self.qd, plan.qd),
                                  (self.tau, plan.tau))))

    @property
    def end(self) -> float:
        """Last sample time [s]."""
        return float(self.times[-1])

    def sample_many(self, times: np.ndarray) -> JointSamples:
        """The reference at ``times`` [s] (M,) (see the module docstring)."""
        t = np.asarray(times, dtype=float)
        q = np.column_stack([np.interp(t, self.times, column) for column in self.q.T])
        qd = np.column_stack([np.interp(t, self.times, column) for column in self.qd.T])
        held = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0,
                       max(0, self.times.size - 2))
        tau = self.tau[held]
        resting = t > self.times[-1]
        qd[resting] = 0.0
        return JointSamples(q, qd, tau, resting)
