"""Figures of a flight: nominal vs flown vs replanned paths with the mission's regions where
the plan assumed them and where the worker really was (the paper's Fig. replanner3D, as a
top view and a side view), and a box plot of the recovery solve times (the paper's Fig.
replanningTimes)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from stlmission.compiler.semantics.geometry import region_faces  # noqa: E402
from stlmission.runtime.monitor import CriticalSet  # noqa: E402
from stlmission.runtime.simulate import Flight  # noqa: E402

__all__ = ["plot_flight", "plot_solve_times"]


def _box_outline(normals: np.ndarray, offsets: np.ndarray, axes: tuple[int, int]
                 ) -> tuple[np.ndarray, np.ndarray] | None:
    """Outline of a box given by its 6 world faces: the bottom face in a top view (x-y),
    the bounding rectangle of the corners in other views; None for other polytopes."""
    if normals.shape[0] != 6:
        return None
    A, b = normals[:3], offsets[:3]
    lo_A, lo_b = -normals[3:], -offsets[3:]
    try:
        hi = np.linalg.solve(A, b)
        lo = np.linalg.solve(lo_A, lo_b)
    except np.linalg.LinAlgError:
        return None
    # the box's own axes are its face normals: R = A^T maps box to world coordinates
    R = A.T
    local_lo, local_hi = R.T @ lo, R.T @ hi
    corners = np.array([R @ np.array([local_hi[0] if i & 1 else local_lo[0],
                                      local_hi[1] if i & 2 else local_lo[1],
                                      local_hi[2] if i & 4 else local_lo[2]]) for i in range(8)])
    i, j = axes
    bottom = corners[[0, 1, 3, 2]]
    if axes == (0, 1):
        ring = bottom[[0, 1, 2, 3, 0]]
        return ring[:, i], ring[:, j]
    pts = corners[:, [i, j]]
    return (np.array([pts[:, 0].min(), pts[:, 0].max(), pts[:, 0].max(), pts[:, 0].min(),
                      pts[:, 0].min()]),
            np.array([pts[:, 1].min(), pts[:, 1].min(), pts[:, 1].max(), pts[:, 1].max(),
                      pts[:, 1].min()]))


def _regions(mission, frames) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """(name, colour, world normals, offsets) of every region at ``frames``: critical
    containment green, critical avoidance red, the others (handover, corridors) blue."""
    critical = {term.region.name: term.inside
                for term in CriticalSet.from_mission(mission.compiled).terms}
    out = []
    for name, region in mission.compiled.regions.items():
        colour = ("blue" if name not in critical else "green" if critical[name] else "red")
        normals, offsets = region_faces(region, frames)
        out.append((name, colour, normals, offsets))
    return out


def plot_flight(flight: Flight, mission, path: Path) -> None:
    """Top (x-y) and side (x-z) views: every region at the pose the plan assumed (thin,
    dotted where a frame moved) and where the worker really was at the end (solid), the
    worker's track (purple), nominal plan (dashed), flown path (black), recoveries (red),
    adopted mission re-plans (orange), trigger points (red dots)."""
    assumed = mission.frame_poses()
    true = flight.final_frames or assumed
    moved = {name for name in assumed if name in true and not (
        np.allclose(true[name].position, assumed[name].position)
        and np.allclose(true[name].rotation, assumed[name].rotation))}
    in_moved_frame = {name for name, region in mission.compiled.regions.items()
                      if region.frame in moved}
    table = flight.table
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    cols = ["p_x", "p_y", "p_z"]
    for ax, (i, j), labels in zip(axes, [(0, 1), (0, 2)], [("x", "y"), ("x", "z")],
                                  strict=True):
        first_dotted = True
        for name, colour, normals, offsets in _regions(mission, assumed):
            outline = _box_outline(normals, offsets, (i, j))
            if outline is None:
                continue
            dotted = name in in_moved_frame
            label = name if not dotted else "regions at the planned pose" if first_dotted \
                else None
            first_dotted = first_dotted and not dotted
            ax.plot(*outline, color=colour, lw=0.8, ls=":" if dotted else "-", label=label)
        for name, colour, normals, offsets in _regions(mission, true):
            outline = _box_outline(normals, offsets, (i, j))
            if name in in_moved_frame and outline is not None:
                ax.plot(*outline, color=colour, lw=1.4, label=f"{name} (true)")
        for frame in assumed:
            if f"frame_{frame}_x" in table:
                track = table[[f"frame_{frame}_{a}" for a in "xyz"]].to_numpy()
                ax.plot(track[:, i], track[:, j], color="purple", lw=2)
                ax.plot(track[-1, i], track[-1, j], "^", color="purple", ms=8,
                        label=f"{frame} (true)")
        nominal = flight.nominal.states
        ax.plot(nominal[:, i], nominal[:, j], "--", color="gray", label="nominal")
        ax.plot(table[cols[i]], table[cols[j]], color="black", lw=1.2, label="flown")
        for k, recovery in enumerate(flight.recoveries.values()):
            ax.plot(recovery.states[:, i], recovery.states[:, j], color="red", lw=1.5,
                    label="recovery" if k == 0 else None)
        for k, (index, plan) in enumerate(flight.mission_plans.items()):
            later = plan.times >= flight.events[index].t_start - 1e-9
            ax.plot(plan.states[later, i], plan.states[later, j], color="orange", lw=1.5,
                    label="mission re-plan" if k == 0 else None)
        for event in flight.events:
            if not len(table):
                break
            row = table.iloc[int(np.searchsorted(table["t"].to_numpy(), event.time))
                             if event.time < table["t"].iloc[-1] else -1]
            ax.plot(row[cols[i]], row[cols[j]], "o", color="red", ms=5)
        ax.set_xlabel(f"{labels[0]} [m]")
        ax.set_ylabel(f"{labels[1]} [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=6, loc="best")
    fig.suptitle(f"{mission.name}: nominal, flown and replanned paths; "
                 f"mission robustness {flight.summary.get('mission_robustness', float('nan')):.3f}")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_solve_times(solve_times_s: list[float] | np.ndarray, path: Path,
                     title: str = "Recovery solve times") -> None:
    """Box plot of solve times [s] (shown in ms)."""
    fig, ax = plt.subplots(figsize=(4, 5))
    values = 1e3 * np.asarray(solve_times_s, dtype=float)
    if values.size:
        ax.boxplot(values, whis=1.5)
    ax.set_ylabel("solve time [ms]")
    ax.set_xticks([1], ["replanning"])
    ax.set_title(f"{title} (n = {values.size})", fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
