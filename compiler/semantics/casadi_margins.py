"""CasADi margins of IR predicates over symbolic signals (the NLP side of `robustness`).

Signals are CasADi matrices of shape (width, L), one column per sample. A predicate's
margin is a list of *components* (rows 1 x L, divided by the predicate's scale) whose
minimum is the exact margin, so the exact planner constrains each (``c >= t``), the exact
epigraph of the min. ``abs(E) <= c`` gives the two components ``(c - E)/s``, ``(c + E)/s``;
``wrap(A - course)`` is the regularised angle from the horizontal velocity to heading A
(equal to the exact value while moving; the exact verification decides at rest); other
``wrap(a)`` is ``atan2(sin a, cos a)`` and ``speed`` is ``sqrt(|v|^2 + SPEED_EPSILON)``.
The expressions and derived signals are those of `expressions`, in `CasadiAlgebra`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import casadi

from stlmission.compiler import ir
from stlmission.compiler.semantics.arithmetic import BINARY_OPERATIONS
from stlmission.compiler.semantics.expressions import (
    course,
    expression_value,
    rotor_speed,
    speed,
)
from stlmission.compiler.semantics.frame_signals import frame_signal
from stlmission.compiler.semantics.geometry import FramePose, region_faces, shape_faces
from stlmission.compiler.vehicles.state_layout import StateLayout

SPEED_EPSILON = 1e-12  # [m^2/s^2] keeps d|v|/dv finite at rest
HEADING_EPSILON = 1e-3  # [m/s] regularises the heading angle at rest

Symbolic = casadi.MX | casadi.SX | casadi.DM
POSE_ROWS = 12  # a frame pose as CasADi rows: origin (3) [m], then rotation (9) row-major


@dataclass(frozen=True)
class SymbolicPose:
    """A frame's pose as CasADi rows (12 x L, or 12 x 1 for every sample): origin x, y, z
    [m], then the rotation (frame to world) row by row; the NLP's pose parameters, so a
    worker who moves, or moves sample by sample, needs no rebuild."""

    rows: Symbolic

    @staticmethod
    def values(pose: FramePose, length: int) -> casadi.DM:
        """The rows (12 x ``length``) of a numeric pose: constant (position (3,), rotation
        (3, 3)) or per sample (position (length, 3), rotation (length, 3, 3))."""
        import numpy as np

        position = np.asarray(pose.position, dtype=float)
        rotation = np.asarray(pose.rotation, dtype=float)
        if position.ndim == 1:
            column = np.concatenate([position, rotation.ravel()])[:, None]
            return casadi.DM(np.repeat(column, length, axis=1))
        if position.shape != (length, 3) or rotation.shape != (length, 3, 3):
            raise ValueError(f"a pose per sample needs position ({length}, 3) and rotation "
                             f"({length}, 3, 3)")
        return casadi.DM(np.vstack([position.T, rotation.reshape(length, 9).T]))



@dataclass(frozen=True, slots=True)
class CasadiAlgebra:
    """CasADi values (width x L, or 1 x 1 for a constant) of IR expressions;
    ``heading_epsilon`` [m/s] regularises the heading angle at rest."""

    heading_epsilon: float = HEADING_EPSILON

    def constant(self, value: float) -> Symbolic:
        return casadi.DM(value)

    def signal(self, signals: Mapping[str, Symbolic], ref: ir.SignalRef) -> Symbolic:
        value = signals[ref.name] if ref.frame is None else frame_signal(self, signals, ref)
        return value if ref.component is None else value[ref.component, :]

    def row(self, value: Symbolic, index: int) -> Symbolic:
        """Row ``index`` (1 x L) of a vector value."""
        return value[index, :]

    def stack(self, rows: Sequence[Symbolic]) -> Symbolic:
        """Rows (1 x L) as one vector value (width x L)."""
        return casadi.vertcat(*rows)

    def binary(self, op: str, lhs: Symbolic, rhs: Symbolic) -> Symbolic:
        if lhs.shape != rhs.shape and lhs.numel() > 1 and rhs.numel() > 1:
            lhs, rhs = _broadcast(lhs, rhs)
        return BINARY_OPERATIONS[op](lhs, rhs)

    def call(self, function: str, arg: Symbolic) -> Symbolic:
        if function == "wrap":
            return casadi.atan2(casadi.sin(arg), casadi.cos(arg))
        if function == "abs":
            return casadi.fabs(arg)
        if function == "sqrt":
            return casadi.sqrt(casadi.fmax(arg, 0))
        if function == "norm":
            return casadi.sqrt(casadi.sum1(arg**2))
        if function == "sin":
            return casadi.sin(arg)
        return casadi.cos(arg)

    def heading_difference(self, angle: Symbolic, signals: Mapping[str, Symbolic]
                           ) -> Symbolic:
        """wrap(A - course) as the angle from the horizontal velocity to heading A: no
        wrap and no raw course, so its derivatives scale as 1/|v_xy| instead of jumping."""
        v = signals["velocity"]
        c, s = casadi.cos(angle), casadi.sin(angle)
        return _atan2_regular(s * v[0, :] - c * v[1, :], c * v[0, :] + s * v[1, :],
                              self.heading_epsilon)

    def sqrt(self, value: Symbolic) -> Symbolic:
        return casadi.sqrt(value)

    def atan2(self, y: Symbolic, x: Symbolic) -> Symbolic:
        return casadi.atan2(y, x)

    def fmax(self, value: Symbolic, bound: float) -> Symbolic:
        return casadi.fmax(value, bound)

    def sum_squares(self, vector: Symbolic) -> Symbolic:
        return casadi.sum1(vector**2)

    def unknown(self, e: ir.Expr) -> Exception:
        return ValueError(f"cannot build a CasADi expression for {e!r}")


CASADI = CasadiAlgebra()


def state_signals(states: Symbolic, rotor_count: int, force_coefficient: float,
                  layout: StateLayout | None = None) -> dict[str, Symbolic]:
    """Vehicle signals (width x L) from a state matrix (layout.state_size x L).

    State layout of `compiler.vehicles.state_layout` (default: a rigid vehicle's 12 + N_p):
    p, eta, v (world), omega (body), the joints' q, q_dot, then xi [N]. Rotor speed [Hz] =
    sqrt(xi / c_f), c_f [N/Hz^2]. An articulated vehicle's joints give ``joint.NAME``
    [rad] and ``joint.NAME.rate`` [rad/s], and ``joint.NAME.torque`` [N m] when the
    matrix has the joint torques stacked under the states (`signal_matrix`).
    """
    layout = layout or StateLayout(rotor_count)
    v = states[layout.velocity, :]
    xi = states[layout.rotor_forces, :]
    signals = {
        "position": states[layout.position, :],
        "euler": states[layout.euler, :],
        "roll": states[3, :],
        "pitch": states[4, :],
        "yaw": states[5, :],
        "velocity": v,
        "speed": speed(CASADI, v, SPEED_EPSILON),
        "horizontal_speed": speed(CASADI, v[0:2, :], SPEED_EPSILON),
        "angular_velocity": states[layout.omega, :],
        "course": course(CASADI, v[0, :], v[1, :]),
        "rotor_force": xi,
        "rotor_speed": rotor_speed(CASADI, xi, force_coefficient),
    }
    has_torques = states.shape[0] >= layout.state_size + layout.n_joints
    for j, name in enumerate(layout.joints):
        signals[f"joint.{name}"] = states[layout.joint_angles.start + j, :]
        signals[f"joint.{name}.rate"] = states[layout.joint_rates.start + j, :]
        if has_torques:
            signals[f"joint.{name}.torque"] = states[layout.state_size + j, :]
    return signals


def signal_matrix(states: Symbolic, torques: Symbolic) -> Symbolic:
    """States (nx, N+1) with the joint torques (n_j, N) stacked under them, the last
    sample's 0 (as the trajectory table has it): what `state_signals` reads joint torques
    from."""
    zero = casadi.DM.zeros(torques.shape[0], 1) if isinstance(torques, casadi.DM) else \
        type(torques).zeros(torques.shape[0], 1)
    return casadi.vertcat(states, casadi.horzcat(torques, zero))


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
    algebra = CASADI if heading_epsilon is None else CasadiAlgebra(heading_epsilon)
    return expression_value(e, signals, algebra)


def _atan2_regular(y: Symbolic, x: Symbolic, epsilon: float = HEADING_EPSILON) -> Symbolic:
    """atan2(y, x) as 2 atan(y / (sqrt(x^2 + y^2 + e^2) + x)): finite derivatives at
    rest (e = ``epsilon`` m/s). With v = (x, y) at angle d: the denominator is
    |v| (1 + cos d) + e^2 / (2 |v|) + ..., so the error is small, relative O(e^2 / |v|^2),
    only where |v| (1 + cos d) is large against e^2 / |v|; near a reversed direction
    (d -> +-pi, 1 + cos d ~ (pi - |d|)^2 / 2) it is governed by |v| (pi - |d|) against e:
    where |v| (pi - |d|) is not well above e the angle is pulled towards 0, by up to pi
    (a heading yaw - course near +-pi: at |v_xy| = 9.4 mm/s a heading margin of -3.21
    here against the exact evaluator's -5.22)."""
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
        region = regions[p.region]
        pose = frames.get(region.frame) if region.frame is not None else None
        if isinstance(pose, FramePose) and pose.timed:  # a numeric pose per sample
            pose = SymbolicPose(SymbolicPose.values(pose, length))
        if isinstance(pose, SymbolicPose):
            return _symbolic_region_rows(region, pose, position, p.scale)
        normals, offsets = region_faces(region, frames)
        if normals.ndim != 2:
            raise ValueError("the planner needs one nominal pose per frame")
        rows = []
        for normal, offset in zip(normals, offsets, strict=True):
            rows.append((offset - casadi.DM(normal).T @ position) / p.scale)
        return rows
    raise ValueError(f"cannot build CasADi margins for {type(p).__name__}")


def _symbolic_region_rows(region: ir.Region, pose: SymbolicPose, position: Symbolic,
                          scale: float) -> list[Symbolic]:
    """Face rows (b - n . q) / scale of a region in a frame with a symbolic pose, q =
    R^T (p - o) the position in frame coordinates (per sample when the pose is)."""
    normals, offsets = shape_faces(region.shape)
    rows = pose.rows
    difference = position - rows[0:3, :]
    # q_i = sum_j R[j, i] (p - o)_j; R[j, i] is pose row 3 + 3 j + i
    local = [sum(rows[3 + 3 * j + i, :] * difference[j, :] for j in range(3))
             for i in range(3)]
    out = []
    for normal, offset in zip(normals, offsets, strict=True):
        value = sum(float(normal[i]) * local[i] for i in range(3) if normal[i] != 0.0)
        out.append((float(offset) - value) / scale)
    return out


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
