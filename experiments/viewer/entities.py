"""Where each part of a plan or a flight lives in a recording: its entity paths. The
regions are children of their frame's entity, so they move with the frame's pose."""

from __future__ import annotations

WORLD = "world"
VEHICLE = "world/vehicle"
VEHICLE_BODY = "world/vehicle/body"
PATHS = "world/paths"
SERIES = "series"
ROTOR_SPEEDS = "series/rotor_speed"
MARGINS = "series/margins"
FLIGHT_SERIES = "series/flight"
EVENTS = "events"


def frame(name: str) -> str:
    """The entity of a frame: its pose over time is this entity's transform."""
    return f"{WORLD}/frames/{name}"


def region(name: str, frame_name: str | None) -> str:
    """The entity of a region: under its frame's entity, or under the world's."""
    parent = frame(frame_name) if frame_name is not None else WORLD
    return f"{parent}/regions/{name}"


def path(name: str) -> str:
    """The entity of a path: planned, nominal, flown, recovery/<k>, replan/<k>."""
    return f"{PATHS}/{name}"


def rotor_speed(rotor: int) -> str:
    """The entity of rotor ``rotor``'s speed (counted from 1)."""
    return f"{ROTOR_SPEEDS}/rotor_{rotor}"


def margin(predicate: str) -> str:
    """The entity of a named predicate's robustness over time."""
    return f"{MARGINS}/{predicate}"
