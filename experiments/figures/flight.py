"""Figures of a flight: nominal vs flown vs replanned paths with the mission's regions where
the plan assumed them and where the worker really was (the paper's Fig. replanner3D, as a
top view and a side view), and every replanning solve time of the flight (the paper's Fig.
replanningTimes)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from stlmission.compiler.semantics.geometry import region_faces  # noqa: E402
from stlmission.experiments.figures.frame_paths import (  # noqa: E402
    frame_paths,
    replanned_paths,
)
from stlmission.experiments.figures.region_styles import RegionStyle, region_styles  # noqa: E402
from stlmission.runtime.simulate import Event, Flight  # noqa: E402

__all__ = ["draw_flight", "draw_solve_times", "plot_flight", "plot_solve_times"]

# a re-planned path's colour by what it re-planned: the paper's short recovery or the whole
# mission; none is a region's colour (`region_styles`: red is behind, orange the stop)
KIND_COLOURS = {"recovery": "magenta", "mission": "navy"}
KIND_NAMES = {"recovery": "recovery (to the nominal plan)",
              "mission": "mission re-plan (the worker moved)"}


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


def _regions(mission, frames) -> list[tuple[RegionStyle, np.ndarray, np.ndarray]]:
    """(style, world normals, offsets) of every region at ``frames``: each region in its
    own colour, named by the predicate that reads it (`region_styles`)."""
    styles = region_styles(mission)
    return [(styles[name], *region_faces(region, frames))
            for name, region in mission.compiled.regions.items()]


def plot_flight(flight: Flight, mission, path: Path) -> None:
    """Write ``flight.png``: the figure of `draw_flight`."""
    fig = draw_flight(flight, mission)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def draw_flight(flight: Flight, mission) -> Figure:
    """Top (x-y) and side (x-z) views: every region in its colour, named by the predicate
    reading it, at the pose the plan assumed (dotted where a frame moved) and where the
    worker really was at the end (solid), the worker's track (purple), nominal plan
    (dashed), flown path (black) and the flown paths of the frames the formula's region
    predicates read (brown, dashed: ``tool.position in handover``), recoveries (magenta),
    adopted mission re-plans (navy; their frames' paths dashed), trigger points (magenta
    dots); one legend beside the views."""
    assumed = mission.frame_poses()
    true = flight.final_frames or assumed
    moved = {name for name in assumed if name in true and not (
        np.allclose(true[name].position, assumed[name].position)
        and np.allclose(true[name].rotation, assumed[name].rotation))}
    in_moved_frame = {name for name, region in mission.compiled.regions.items()
                      if region.frame in moved}
    table = flight.table
    # the frames whose region predicates the mission reads (a tool held out, an arm's tip)
    tracks = frame_paths(mission, table) if len(table) else {}
    replans = replanned_paths(mission, flight)
    fig, axes = plt.subplots(1, 2, figsize=(14, 5.5))
    cols = ["p_x", "p_y", "p_z"]
    views = [((0, 1), ("x", "y"), "top view (x-y)"), ((0, 2), ("x", "z"), "side view (x-z)")]
    for ax, ((i, j), labels, title) in zip(axes, views, strict=True):
        first_dotted = True
        for style, normals, offsets in _regions(mission, assumed):
            outline = _box_outline(normals, offsets, (i, j))
            if outline is None:
                continue
            dotted = style.region in in_moved_frame
            label = style.label if not dotted else \
                "regions where the plan assumed the worker (dotted)" if first_dotted else None
            first_dotted = first_dotted and not dotted
            ax.plot(*outline, color=style.colour, lw=0.8, ls=":" if dotted else "-",
                    label=label)
        for style, normals, offsets in _regions(mission, true):
            outline = _box_outline(normals, offsets, (i, j))
            if style.region in in_moved_frame and outline is not None:
                ax.plot(*outline, color=style.colour, lw=1.4,
                        label=f"{style.label} (where the worker was)")
        for frame in assumed:
            if f"frame_{frame}_x" in table:
                track = table[[f"frame_{frame}_{a}" for a in "xyz"]].to_numpy()
                ax.plot(track[:, i], track[:, j], color="purple", lw=2)
                ax.plot(track[-1, i], track[-1, j], "^", color="purple", ms=8,
                        label=f"frame {frame}: where it was at the end")
        nominal = flight.nominal.states
        ax.plot(nominal[:, i], nominal[:, j], "--", color="gray", label="nominal plan")
        ax.plot(table[cols[i]], table[cols[j]], color="black", lw=1.2, label="flown path")
        for name, positions in tracks.items():
            ax.plot(positions[:, i], positions[:, j], "--", color="tab:brown", lw=1,
                    label=f"{name}'s flown path")
        for k, recovery in enumerate(flight.recoveries.values()):
            ax.plot(recovery.states[:, i], recovery.states[:, j],
                    color=KIND_COLOURS["recovery"], lw=1.5,
                    label="recovery" if k == 0 else None)
        for k, replan in enumerate(replans.values()):
            ax.plot(replan.vehicle[:, i], replan.vehicle[:, j],
                    color=KIND_COLOURS["mission"], lw=1.5,
                    label="mission re-plan" if k == 0 else None)
            for name, positions in replan.frames.items():
                ax.plot(positions[:, i], positions[:, j], "--", color=KIND_COLOURS["mission"],
                        lw=1, label=f"{name}'s re-planned path" if k == 0 else None)
        for k, event in enumerate(flight.events):
            if not len(table):
                break
            row = table.iloc[int(np.searchsorted(table["t"].to_numpy(), event.time))
                             if event.time < table["t"].iloc[-1] else -1]
            ax.plot(row[cols[i]], row[cols[j]], "o", color=KIND_COLOURS["recovery"], ms=5,
                    label="trigger" if k == 0 else None)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(f"{labels[0]} [m]")
        ax.set_ylabel(f"{labels[1]} [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="center right", fontsize=7,
               title="regions (predicate: what it asks) and paths", title_fontsize=7)
    robustness = flight.summary.get("mission_robustness", float("nan"))
    fig.suptitle(f"{mission.name}: nominal, flown and replanned paths among the mission's "
                 f"regions; flown mission robustness {robustness:.3f} against where the worker "
                 f"was ({len(flight.events)} trigger(s))", fontsize=10)
    fig.subplots_adjust(left=0.05, right=0.74, bottom=0.1, top=0.9, wspace=0.2)
    return fig


def plot_solve_times(events: Sequence[Event], path: Path) -> None:
    """Write ``solve_times.png``: the figure of `draw_solve_times`."""
    fig = draw_solve_times(events)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def draw_solve_times(events: Sequence[Event]) -> Figure:
    """One bar per replanning solve of a flight [ms], in trigger order, labelled with its
    trigger time and its value, coloured by kind (recovery, mission re-plan); the title
    gives their number, median and max. Monitor-only triggers solved nothing: not drawn."""
    solved = [e for e in events if e.status != "monitor only"]
    values = np.array([1e3 * e.solve_time for e in solved], dtype=float)
    fig, ax = plt.subplots(figsize=(max(5.0, 1.0 + 0.6 * len(solved)), 4.5))
    positions = np.arange(1, len(solved) + 1)
    bars = ax.bar(positions, values, color=[KIND_COLOURS.get(e.kind, "tab:gray")
                                            for e in solved], width=0.6)
    if len(solved) <= 30:  # beyond that the numbers overlap; the axis reads them
        ax.bar_label(bars, labels=[f"{v:.0f}" if v >= 10 else f"{v:.1f}" for v in values],
                     fontsize=7, padding=2)
        ax.set_xticks(positions, [f"{e.time:.1f} s" for e in solved], fontsize=7,
                      rotation=45 if len(solved) > 8 else 0)
    kinds = [Patch(color=KIND_COLOURS.get(kind, "tab:gray"), label=KIND_NAMES.get(kind, kind))
             for kind in dict.fromkeys(e.kind for e in solved)]
    if solved:
        ax.legend(handles=kinds, fontsize=7, loc="upper left")
        summary = (f"{len(solved)} solve(s), median {np.median(values):.1f} ms, "
                   f"max {values.max():.1f} ms")
    else:
        ax.text(0.5, 0.5, "no trigger needed a solve", transform=ax.transAxes,
                ha="center", va="center")
        summary = "no solves"
    ax.set_ylim(bottom=0.0, top=1.25 * values.max() if values.size else 1.0)
    ax.set_xlim(0.3, len(solved) + 0.7)
    ax.set_xlabel("replanning solve, at its trigger time t [s]")
    ax.set_ylabel("solve time [ms]")
    ax.set_title(f"Replanning solve times of the flight\n{summary}", fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    return fig
