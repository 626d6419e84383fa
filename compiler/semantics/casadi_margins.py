"""CasADi margins of IR predicates over symbolic signals (the NLP side of `robustness`).

Signals are CasADi matrices of shape (width, L): one column per sample k. The margin of a
predicate is returned as a list of *components* (rows 1 x L, same units as
`robustness._Evaluator.predicate`: divided by the predicate's scale) whose minimum is the
exact margin; the exact planner constrains every component separately (``c >= t``), which
is the exact epigraph of the min, with no smoothing.

Two rewrites keep the NLP well conditioned without changing the value where it matters:

- ``abs(E) <= c`` is split into the two components ``(c - E)/s`` and ``(c + E)/s`` (their
  min is ``(c - |E|)/s`` exactly);
- ``wrap(A - course)`` (course = atan2(v_y, v_x)) is written
  ``atan2(sin A v_x - cos A v_y, cos A v_x + sin A v_y)``, the angle between the heading
  A and the horizontal velocity. It equals the evaluator's value whenever the horizontal
  speed is non-zero (the only case in which the heading disjunct is ever chosen, as the
  vehicle moves), and needs neither a wrap nor the raw course angle, so its derivatives
  scale as 1/|v_xy| instead of jumping by 2 pi. At v_xy = 0 it differs from NumPy's
  atan2(0, 0) = 0 convention; the verification by the exact evaluator decides.
- other ``wrap(a)`` is ``atan2(sin a, cos a)``; ``speed`` is ``sqrt(|v|^2 + 1e-12)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import casadi
import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.semantics.arithmetic import BINARY_OPERATIONS
from stlmission.compiler.semantics.geometry import FramePose, region_faces

SPEED_EPSILON = 1e-12  # [m^2/s^2] keeps d|v|/dv finite at rest

Symbolic = casadi.MX | casadi.SX | casadi.DM


def state_signals(states: Symbolic, rotor_count: int, force_coefficient: float
                  ) -> dict[str, Symbolic]:
    """Vehicle signals (width x L) from a state matrix (12 + N_p) x L.

    State layout of `compiler.dynamics`: p, eta, v (world), omega (body), xi [N].
    Rotor speed [Hz] = sqrt(xi / c_f), c_f [N/Hz^2].
    """
    v = states[6:9, :]
    xi = states[12:12 + rotor_count, :]
    return {
        "position": states[0:3, :],
        "euler": states[3:6, :],
        "roll": states[3, :],
        "pitch": states[4, :],
        "yaw": states[5, :],
        "velocity": v,
        "speed": casadi.sqrt(casadi.sum1(v**2) + SPEED_EPSILON),
        "horizontal_speed": casadi.sqrt(casadi.sum1(v[0:2, :] ** 2) + SPEED_EPSILON),
        "angular_velocity": states[9:12, :],
        "course": casadi.atan2(v[1, :], v[0, :]),
        "rotor_force": xi,
        "rotor_speed": casadi.sqrt(casadi.fmax(xi, 0) / force_coefficient),
    }


def _rows(value: Symbolic, rows: int) -> Symbolic:
    if value.shape[0] == rows:
        return value
    if value.shape[0] == 1:
        return casadi.repmat(value, rows, 1)
    raise ValueError(f"cannot broadcast {value.shape[0]} rows against {rows}")


def _broadcast(a: Symbolic, b: Symbolic) -> tuple[Symbolic, Symbolic]:
    rows = max(a.shape[0], b.shape[0])
    cols = max(a.shape[1], b.shape[1])
    a, b = _rows(a, rows), _rows(b, rows)
    if a.shape[1] != cols:
        a = casadi.repmat(a, 1, cols)
    if b.shape[1] != cols:
        b = casadi.repmat(b, 1, cols)
    return a, b


def expr_value(e: ir.Expr, signals: Mapping[str, Symbolic],
               heading_epsilon: float | None = None) -> Symbolic:
    """CasADi value (width x L, or 1 x 1 for a constant) of an IR expression;
    ``heading_epsilon`` [m/s] regularises the heading angle (default ``HEADING_EPSILON``)."""
    if isinstance(e, ir.Const):
        return casadi.DM(e.value)
    if isinstance(e, ir.SignalRef):
        value = signals[e.name]
        return value if e.component is None else value[e.component, :]
    if isinstance(e, ir.Negate):
        return -expr_value(e.arg, signals, heading_epsilon)
    if isinstance(e, ir.Binary):
        lhs = expr_value(e.lhs, signals, heading_epsilon)
        rhs = expr_value(e.rhs, signals, heading_epsilon)
        if lhs.shape != rhs.shape and lhs.numel() > 1 and rhs.numel() > 1:
            lhs, rhs = _broadcast(lhs, rhs)
        return BINARY_OPERATIONS[e.op](lhs, rhs)
    if isinstance(e, ir.Call):
        if e.function == "wrap":
            heading = _heading_difference(e.args[0], signals, heading_epsilon)
            if heading is not None:
                return heading
            arg = expr_value(e.args[0], signals, heading_epsilon)
            return casadi.atan2(casadi.sin(arg), casadi.cos(arg))
        arg = expr_value(e.args[0], signals, heading_epsilon)
        if e.function == "abs":
            return casadi.fabs(arg)
        if e.function == "sqrt":
            return casadi.sqrt(casadi.fmax(arg, 0))
        if e.function == "norm":
            return casadi.sqrt(casadi.sum1(arg**2))
        if e.function == "sin":
            return casadi.sin(arg)
        if e.function == "cos":
            return casadi.cos(arg)
    raise ValueError(f"cannot build a CasADi expression for {e!r}")


def _heading_difference(arg: ir.Expr, signals: Mapping[str, Symbolic],
                        epsilon: float | None = None) -> Symbolic | None:
    """wrap(A - course) as the angle from the horizontal velocity to heading A."""
    if not (isinstance(arg, ir.Binary) and arg.op == "-"
            and isinstance(arg.rhs, ir.SignalRef) and arg.rhs.name == "course"):
        return None
    angle = expr_value(arg.lhs, signals, epsilon)
    v = signals["velocity"]
    c, s = casadi.cos(angle), casadi.sin(angle)
    return _atan2_regular(s * v[0, :] - c * v[1, :], c * v[0, :] + s * v[1, :],
                          HEADING_EPSILON if epsilon is None else epsilon)


HEADING_EPSILON = 1e-3  # [m/s] regularises the heading angle at rest


def _atan2_regular(y: Symbolic, x: Symbolic, epsilon: float = HEADING_EPSILON) -> Symbolic:
    """atan2(y, x) as 2 atan(y / (sqrt(x^2 + y^2 + e^2) + x)): finite derivatives at
    rest (e = ``epsilon`` m/s); relative error O(e^2 / |v|^2) when moving."""
    radius = casadi.sqrt(x**2 + y**2 + epsilon**2)
    return 2 * casadi.atan(y / (radius + x))


def _split_rows(value: Symbolic, length: int) -> list[Symbolic]:
    if value.shape[1] != length:
        value = casadi.repmat(value, 1, length)
    return [value[i, :] for i in range(value.shape[0])]


def predicate_components(
    p: ir.Predicate,
    signals: Mapping[str, Symbolic],
    regions: Mapping[str, ir.Region],
    frames: Mapping[str, FramePose],
    length: int,
    heading_epsilon: float | None = None,
) -> list[Symbolic]:
    """Rows (1 x L) whose minimum is the exact (scaled) margin of predicate ``p``
    (``heading_epsilon``: `expr_value`)."""
    if isinstance(p, ir.Compare):
        abs_side = p.lhs if p.op == "<=" else p.rhs
        other = p.rhs if p.op == "<=" else p.lhs
        if isinstance(abs_side, ir.Call) and abs_side.function == "abs":
            inner = expr_value(abs_side.args[0], signals, heading_epsilon)
            bound = expr_value(other, signals, heading_epsilon)
            parts = [(bound - inner) / p.scale, (bound + inner) / p.scale]
        else:
            lhs = expr_value(p.lhs, signals, heading_epsilon)
            rhs = expr_value(p.rhs, signals, heading_epsilon)
            parts = [(lhs - rhs if p.op == ">=" else rhs - lhs) / p.scale]
        return [row for part in parts for row in _split_rows(part, length)]
    if isinstance(p, ir.InRange):
        value = expr_value(p.expr, signals, heading_epsilon)
        lower = (value - expr_value(p.lo, signals, heading_epsilon)) / p.scale
        upper = (expr_value(p.hi, signals, heading_epsilon) - value) / p.scale
        return _split_rows(lower, length) + _split_rows(upper, length)
    if isinstance(p, ir.InRegion):
        position = expr_value(p.expr, signals, heading_epsilon)
        normals, offsets = region_faces(regions[p.region], frames)
        if normals.ndim != 2:
            raise ValueError("the planner needs one nominal pose per frame")
        rows = []
        for normal, offset in zip(normals, offsets, strict=True):
            rows.append((offset - casadi.DM(normal).T @ position) / p.scale)
        return rows
    raise ValueError(f"cannot build CasADi margins for {type(p).__name__}")


def exact_min(rows: Sequence[Symbolic]) -> Symbolic:
    """Elementwise exact minimum of rows."""
    out = rows[0]
    for row in rows[1:]:
        out = casadi.fmin(out, row)
    return out


def exact_max(rows: Sequence[Symbolic]) -> Symbolic:
    """Elementwise exact maximum of rows."""
    out = rows[0]
    for row in rows[1:]:
        out = casadi.fmax(out, row)
    return out


def predicate_margin(p: ir.Predicate, signals, regions, frames, length: int) -> Symbolic:
    """The exact margin (1 x L) of a predicate: min of its components."""
    return exact_min(predicate_components(p, signals, regions, frames, length))


def face_numbers(region: ir.Region, frames: Mapping[str, FramePose]
                 ) -> tuple[np.ndarray, np.ndarray]:
    """World faces (F, 3), (F,) of a region at the nominal frame poses."""
    return region_faces(region, frames)
