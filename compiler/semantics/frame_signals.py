"""Signals of a frame of the vehicle's body (``tool.position``, ``tool.velocity``): the
forward kinematics of a point fixed to the rigid body, written once over an expression
algebra (NumPy rows (1, B, L), CasADi rows 1 x L).

With p the CoM position [m], eta = (roll, pitch, yaw) [rad] (ZYX: R = Rz Ry Rx, body to
world, `vehicles.dynamics.rotation_from_euler`), v the CoM velocity (world) [m/s] and omega
the body angular velocity [rad/s], a point at ``offset`` o [m] (body axes, from the CoM) is

    position  p + R(eta) o
    velocity  v + R(eta) (omega x o)

both in world axes; tested against Pinocchio's frame placement and velocity.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace
from typing import Any, Protocol

from stlmission.compiler import ir


class RowAlgebra(Protocol):
    """What the kinematics needs of an algebra: rows of a vector value, a stack of rows,
    and cos, sin (`expressions.ExpressionAlgebra.call`)."""

    def row(self, value: Any, index: int) -> Any: ...
    def stack(self, rows: Sequence[Any]) -> Any: ...
    def call(self, function: str, arg: Any) -> Any: ...


def rotation_rows(algebra: RowAlgebra, euler: Any) -> list[list[Any]]:
    """R(eta) entry by entry (R[i][j], each a row of samples) from the euler rows."""
    roll, pitch, yaw = (algebra.row(euler, i) for i in range(3))
    cr, sr = algebra.call("cos", roll), algebra.call("sin", roll)
    cp, sp = algebra.call("cos", pitch), algebra.call("sin", pitch)
    cy, sy = algebra.call("cos", yaw), algebra.call("sin", yaw)
    return [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]


def rotate(rotation: list[list[Any]], vector: Sequence[Any | float]) -> list[Any]:
    """R w for w given per component (rows, or floats of a constant vector; exact zeros
    are skipped, so an offset along one body axis costs one column of R)."""
    out = []
    for i in range(3):
        terms = [rotation[i][j] * w for j, w in enumerate(vector)
                 if not (isinstance(w, float) and w == 0.0)]
        out.append(sum(terms[1:], terms[0]) if terms else 0.0)
    return out


def frame_position(algebra: RowAlgebra, position: Any, euler: Any,
                   offset: tuple[float, float, float]) -> Any:
    """World position [m] p + R(eta) o of the body point at ``offset`` [m]."""
    turned = rotate(rotation_rows(algebra, euler), [float(o) for o in offset])
    return algebra.stack([algebra.row(position, i) + turned[i] for i in range(3)])


def frame_velocity(algebra: RowAlgebra, velocity: Any, euler: Any, angular_velocity: Any,
                   offset: tuple[float, float, float]) -> Any:
    """World velocity [m/s] v + R(eta) (omega x o) of the body point at ``offset`` [m]."""
    wx, wy, wz = (algebra.row(angular_velocity, i) for i in range(3))
    ox, oy, oz = (float(o) for o in offset)
    # omega x o, dropping the products with a zero offset component
    cross = [_difference(_product(wy, oz), _product(wz, oy)),
             _difference(_product(wz, ox), _product(wx, oz)),
             _difference(_product(wx, oy), _product(wy, ox))]
    turned = rotate(rotation_rows(algebra, euler), cross)
    return algebra.stack([algebra.row(velocity, i) + turned[i] for i in range(3)])


def frame_signal(algebra: RowAlgebra, signals: Mapping[str, Any], ref: ir.SignalRef) -> Any:
    """The whole (3-row) value of a frame's signal ``ref`` (``ref.frame`` set): the table's
    own under `frame_signal_key` if it has one, else from the CoM signals it reads
    (`ir.SignalRef.reads`)."""
    given = signals.get(frame_signal_key(ref))
    if given is not None:
        return given
    frame = ref.frame
    if isinstance(frame, ir.ArmPoint):
        from stlmission.compiler.semantics.arm_frame_signals import arm_frame_signal

        return arm_frame_signal(algebra, signals, ref.name, frame)
    if ref.name == "position":
        return frame_position(algebra, signals["position"], signals["euler"], frame.offset)
    return frame_velocity(algebra, signals["velocity"], signals["euler"],
                          signals["angular_velocity"], frame.offset)


def frame_signal_key(ref: ir.SignalRef) -> str:
    """The name a frame's whole signal may be given under in a signal table
    (``tool.position``), so that it is computed once per table, not once per predicate."""
    return f"{ref.frame.name}.{ref.name}"


def frame_references(refs: Iterable[ir.SignalRef]) -> list[ir.SignalRef]:
    """The distinct whole frame signals (component dropped) among ``refs``."""
    found = {replace(ref, component=None) for ref in refs if ref.frame is not None}
    return sorted(found, key=frame_signal_key)


def _product(row: Any, factor: float) -> Any | float:
    return 0.0 if factor == 0.0 else row * factor


def _difference(a: Any | float, b: Any | float) -> Any | float:
    if isinstance(b, float) and b == 0.0:
        return a
    if isinstance(a, float) and a == 0.0:
        return -b
    return a - b
