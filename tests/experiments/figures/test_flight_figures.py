"""flight.png and solve_times.png say what they show: every region in its own colour,
named by the predicate that reads it, and the flown path of a frame a region predicate
reads; one bar per replanning solve with its value, the count, median and max in the
title, for one solve and for many."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_rgba

from stlmission.experiments.figures.flight import (
    draw_flight,
    draw_solve_times,
    plot_flight,
    plot_solve_times,
)
from stlmission.mission import load_mission
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.simulate import Event, simulate
from tests.experiments.viewer.flights import gust_flight, handover
from tests.support.arm_plan import swinging_arm_plan
from tests.support.paths import SPECS


def _event(index: int, time: float, solve_time: float, kind: str = "recovery",
           status: str = "Solve_Succeeded") -> Event:
    """A trigger at ``time`` [s] whose solve took ``solve_time`` [s]."""
    nan = math.nan
    return Event(index, time, "robustness", 0.3, 0.1, nan, nan, solve_time, 7, status, True,
                 False, "", time + 0.4, time + 2.0, kind=kind)


def test_flight_legend_names_each_region_by_its_predicate_in_its_own_colour():
    figure = draw_flight(gust_flight(), handover())
    try:
        (legend,) = figure.legends
        entries = {text.get_text(): to_rgba(line.get_color())
                   for text, line in zip(legend.get_texts(), legend.get_lines(), strict=True)}
        regions = {"ws: stay in workspace", "obs: stay out of obstacle",
                   "beh: stay out of behind", "vr: stay in stop", "ho: stay in handover",
                   "pr (a term): stay in corridor1", "pr (a term): stay in corridor2",
                   "pr (a term): stay in corridor3"}
        assert regions <= set(entries)
        # the issue: "outside obstacle" and "outside behind" were the same red
        assert len({entries[label] for label in regions}) == len(regions)
        assert {"nominal plan", "flown path", "trigger"} <= set(entries)
        assert "flown mission robustness" in figure._suptitle.get_text()
        assert [ax.get_title() for ax in figure.axes] == ["top view (x-y)", "side view (x-z)"]
    finally:
        plt.close(figure)


@pytest.mark.parametrize(("count", "median", "largest"), [(1, 100.0, 100.0),
                                                          (12, 155.0, 210.0)])
def test_solve_times_draw_one_labelled_bar_per_solve(count, median, largest):
    events = [_event(i, 0.5 * (i + 1), 0.1 + 0.01 * i) for i in range(count)]
    events.append(_event(count, 9.0, 0.0, status="monitor only"))  # solved nothing
    figure = draw_solve_times(events)
    try:
        (ax,) = figure.axes
        bars = ax.containers[0]
        heights = [bar.get_height() for bar in bars]
        assert heights == pytest.approx([100.0 + 10.0 * i for i in range(count)])
        assert [t.get_text() for t in ax.texts] == [f"{h:.0f}" for h in heights]
        assert [t.get_text() for t in ax.get_xticklabels()] == [
            f"{0.5 * (i + 1):.1f} s" for i in range(count)]
        # 100, 110, ... ms: the median of 12 is between the 6th and the 7th
        assert (f"{count} solve(s), median {median:.1f} ms, max {largest:.1f} ms"
                in ax.get_title())
        assert ax.get_ylabel() == "solve time [ms]"
        assert ax.get_ylim()[0] == 0.0
        assert [t.get_text() for t in ax.get_legend().get_texts()] == [
            "recovery (to the nominal plan)"]
    finally:
        plt.close(figure)


def test_solve_times_tell_recoveries_from_mission_replans():
    figure = draw_solve_times([_event(0, 1.0, 0.12), _event(1, 2.5, 3.1, kind="mission")])
    try:
        (ax,) = figure.axes
        colours = [to_rgba(bar.get_facecolor()) for bar in ax.containers[0]]
        assert colours[0] != colours[1]
        assert [t.get_text() for t in ax.get_legend().get_texts()] == [
            "recovery (to the nominal plan)", "mission re-plan (the worker moved)"]
    finally:
        plt.close(figure)


def test_a_flight_without_solves_says_so():
    figure = draw_solve_times([_event(0, 1.0, 0.0, status="monitor only")])
    try:
        (ax,) = figure.axes
        assert "no solves" in ax.get_title()
        assert [t.get_text() for t in ax.texts] == ["no trigger needed a solve"]
    finally:
        plt.close(figure)


def test_the_figures_are_written(tmp_path):
    plot_flight(gust_flight(), handover(), tmp_path / "flight.png")
    plot_solve_times([_event(0, 1.0, 0.12)], tmp_path / "one" / "solve_times.png")
    plot_solve_times([_event(i, i, 0.1) for i in range(40)], tmp_path / "solve_times.png")
    for name in ("flight.png", "one/solve_times.png", "solve_times.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_no_replanned_path_shares_a_region_colour():
    from stlmission.experiments.figures.flight import KIND_COLOURS
    from stlmission.experiments.figures.region_styles import NAMED_COLOURS, OTHER_COLOURS

    regions = {to_rgba(c) for c in (*NAMED_COLOURS.values(), *OTHER_COLOURS)}
    paths = {to_rgba(c) for c in KIND_COLOURS.values()}
    assert len(paths) == len(KIND_COLOURS) and not paths & regions


def test_an_arm_flight_draws_the_tools_flown_path():
    # the arm mission's `ho := tool.position in handover`; its vehicle holds the base at
    # the start while the arm swings (`swinging_arm_plan`): the tool moves, the body not
    mission = load_mission(SPECS / "handover_arm.stl")
    flight = simulate(mission.compiled, swinging_arm_plan(mission.compiled), None, 0,
                      load_runtime_config())
    figure = draw_flight(flight, mission)
    try:
        top, side = ([line for line in ax.get_lines() if line.get_label() == "tool's flown path"]
                     for ax in figure.axes[:2])
        assert len(top) == len(side) == 1
        _, tool_z = side[0].get_data()
        assert np.ptp(flight.table["p_z"]) < 0.02  # [m]
        assert np.ptp(tool_z) > 0.2  # [m]: shoulder 0 -> 0.9 rad swings the tool down
    finally:
        plt.close(figure)
