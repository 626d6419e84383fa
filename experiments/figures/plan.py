"""The plan figure: 3-D path with the regions, and the time series of the paper's
Fig. simulationResults (position, attitude, velocities, rotor speeds, speed); for a planar
vehicle the path in the plane with its boxes, and the time series of its states and inputs."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from stlmission.mission import Mission

from itertools import product
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from stlmission.compiler import ir  # noqa: E402
from stlmission.compiler.semantics.geometry import frame_pose  # noqa: E402
from stlmission.experiments.figures.frame_paths import frame_paths, region_signal  # noqa: E402
from stlmission.experiments.figures.region_styles import region_styles  # noqa: E402


def draw_regions(ax, mission) -> None:
    """Boxes as wire frames, in the world frame (a region's frame at its nominal pose),
    each region named once in the axes' legend."""
    named: set[str] = set()
    styles = region_styles(mission)
    for region in mission.ir.regions:
        # the workspace is the whole scene: its box would only frame the axes
        if (not isinstance(region.shape, ir.Box) or len(region.shape.lo) != 3
                or region.name == "workspace"):
            continue
        colour = styles[region.name].colour
        lo, hi = np.array(region.shape.lo), np.array(region.shape.hi)
        corners = np.array([[(lo, hi)[b][i] for i, b in enumerate(bits)]
                            for bits in product((0, 1), repeat=3)])
        if region.frame is not None:
            pose = frame_pose(mission.ir.frame(region.frame))
            corners = corners @ pose.rotation.T + pose.position
        for a, b in product(range(8), repeat=2):
            if a < b and bin(a ^ b).count("1") == 1:
                label = None if region.name in named else f"region {region.name}"
                named.add(region.name)
                ax.plot(*corners[[a, b]].T, color=colour, linewidth=0.6, alpha=0.6,
                        label=label)


def plan_figure(mission: Mission, trajectory: pd.DataFrame, path: Path) -> None:
    """Write ``plan.png``: the 3-D path with the regions, and the time series with the
    windows the vehicle spends in the stop and handover regions shaded (both legended)."""
    if "p_z" not in trajectory:
        planar_plan_figure(mission, trajectory, path)
        return
    fig = draw_plan(mission, trajectory)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def draw_plan(mission: Mission, trajectory: pd.DataFrame):
    """The figure of `plan_figure` (a matplotlib Figure, not saved)."""
    t = trajectory["t"].to_numpy()
    fig = plt.figure(figsize=(13, 8))
    ax = fig.add_subplot(2, 3, 1, projection="3d")
    draw_regions(ax, mission)
    ax.plot(trajectory["p_x"], trajectory["p_y"], trajectory["p_z"], color="tab:purple",
            label="planned path")
    ax.scatter(*trajectory[["p_x", "p_y", "p_z"]].iloc[0], color="tab:purple", s=12,
               label="start")
    for name, positions in frame_paths(mission, trajectory).items():
        ax.plot(*positions.T, "--", color="tab:brown", linewidth=1, label=f"{name} path")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"{mission.name}: path")
    ax.legend(fontsize=6, loc="upper right", bbox_to_anchor=(0.0, 1.0))
    series = [
        ("position [m]", ["p_x", "p_y", "p_z"]),
        ("attitude [rad]", ["roll", "pitch", "yaw"]),
        ("velocity [m/s]", ["v_x", "v_y", "v_z"]),
        ("rotor speed [Hz]", [c for c in trajectory.columns if c.startswith("rotor_speed_")]),
    ]
    for i, (label, columns) in enumerate(series, start=2):
        ax = fig.add_subplot(2, 3, i)
        for column in columns:
            ax.plot(t, trajectory[column], label=column, linewidth=1)
        ax.set_title(label)
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=6, loc="best")
        _shade_windows(ax, mission, trajectory)
    ax = fig.add_subplot(2, 3, 6)
    speed = np.linalg.norm(trajectory[["v_x", "v_y", "v_z"]].to_numpy(), axis=1)
    ax.plot(t, speed, color="black", linewidth=1)
    ax.set_title("speed [m/s]")
    ax.set_xlabel("t [s]")
    windows = _shade_windows(ax, mission, trajectory)
    if windows:  # one legend for the shading of every time series
        fig.legend(handles=windows, loc="upper right", fontsize=8, ncol=len(windows),
                   title="shaded: inside")
    fig.suptitle(f"{mission.name}: planned trajectory (robustness "
                 f"{_robustness_text(mission, trajectory)}): path and time series")
    # fixed margins: tight_layout measured every tick label once more (0.6 s of 1.4 s)
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.07, top=0.90, wspace=0.25,
                        hspace=0.3)
    return fig


def _robustness_text(mission, trajectory: pd.DataFrame) -> str:
    try:
        return f"{float(mission.robustness(trajectory)):.3f} m"
    except Exception:  # a title must not lose the figure
        return "not evaluated"


def _shade_windows(ax, mission, trajectory) -> list:
    """Shade when the stop (visibility) and handover regions hold what the mission's
    predicate on them puts there (the vehicle, or a frame: ``tool.position in
    handover``); returns a legend handle per shaded region."""
    from matplotlib.patches import Patch

    handles = []
    t = trajectory["t"].to_numpy()
    for name, colour in (("stop", "orange"), ("handover", "green")):
        try:
            mission.ir.region(name)
        except KeyError:
            continue
        signal = region_signal(mission, name)
        inside = mission.robustness(
            trajectory, formula=ir.InRegion(signal, name), trace=True) > 0
        ax.fill_between(t, 0, 1, where=inside, color=colour, alpha=0.12,
                        transform=ax.get_xaxis_transform(), linewidth=0)
        who = "" if signal.frame is None else f" ({signal.frame.name})"
        handles.append(Patch(color=colour, alpha=0.3, label=f"region {name}{who}"))
    return handles


def planar_plan_figure(mission: Mission, trajectory: pd.DataFrame, path: Path) -> None:
    """Path in the plane with the mission's boxes, and every other column over time."""
    t = trajectory["t"].to_numpy()
    columns = [c for c in trajectory.columns if c not in ("t", "p_x", "p_y", "plan_id")]
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
    ax = axes[0]
    for region in mission.ir.regions:
        if isinstance(region.shape, ir.Box) and len(region.shape.lo) == 2:
            (x0, y0), (x1, y1) = region.shape.lo, region.shape.hi
            ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, alpha=0.3,
                                       color=_planar_colour(region.name)))
            ax.annotate(region.name, ((x0 + x1) / 2, (y0 + y1) / 2), fontsize=6,
                        ha="center", va="center")
    ax.plot(trajectory["p_x"], trajectory["p_y"], "o-", color="tab:purple", markersize=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{mission.name}: path (boxes: the mission's regions, named)")
    ax = axes[1]
    for column in columns:
        ax.plot(t, trajectory[column], label=column, linewidth=1)
    ax.set_xlabel("t [s]")
    ax.set_title("states and inputs")
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _planar_colour(name: str) -> str:
    for word, colour in (("obstacle", "black"), ("wall", "black"), ("door", "red"),
                         ("goal", "green"), ("key", "tab:blue"), ("target", "tab:blue")):
        if word in name:
            return colour
    return "tab:gray"
