"""IR expressions and the derived vehicle signals, written once over an algebra: NumPy
(exact values, arrays (width, B, L)) here, CasADi (regularised, matrices (width, L)) in
`casadi_margins`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.semantics.arithmetic import BINARY_OPERATIONS
from stlmission.compiler.semantics.frame_signals import frame_signal


class MonitorError(ValueError):
    """Signals that do not fit the formula (missing, wrong shape, unnormalised)."""


class DivisionByZero(MonitorError):
    """An expression's divisor is 0 at a sample the formula reads: its value, and so the
    robustness, is undefined there (NumPy would give inf or nan, a plausible number)."""


class ExpressionAlgebra(Protocol):
    """The operations an expression needs, on one backend's values."""

    def constant(self, value: float) -> Any: ...
    def signal(self, signals: Mapping[str, Any], ref: ir.SignalRef) -> Any: ...
    def binary(self, op: str, lhs: Any, rhs: Any) -> Any: ...
    def call(self, function: str, arg: Any) -> Any: ...
    def heading_difference(self, angle: Any, signals: Mapping[str, Any]) -> Any | None: ...
    def sqrt(self, value: Any) -> Any: ...
    def atan2(self, y: Any, x: Any) -> Any: ...
    def fmax(self, value: Any, bound: float) -> Any: ...
    def sum_squares(self, vector: Any) -> Any: ...
    def unknown(self, e: ir.Expr) -> Exception: ...


def expression_value(e: ir.Expr, signals: Mapping[str, Any], algebra: ExpressionAlgebra
                     ) -> Any:
    """The value of an IR expression on ``signals`` in ``algebra``."""
    if isinstance(e, ir.Const):
        return algebra.constant(e.value)
    if isinstance(e, ir.SignalRef):
        return algebra.signal(signals, e)
    if isinstance(e, ir.Negate):
        return -expression_value(e.arg, signals, algebra)
    if isinstance(e, ir.Binary):
        lhs = expression_value(e.lhs, signals, algebra)
        rhs = expression_value(e.rhs, signals, algebra)
        try:
            return algebra.binary(e.op, lhs, rhs)
        except DivisionByZero:
            from stlmission.compiler.language.unparse import expr_text

            raise DivisionByZero(
                f"'{expr_text(e)}' divides by zero: '{expr_text(e.rhs)}' is 0 at a sample "
                "of the trajectory") from None
    if isinstance(e, ir.Call) and e.function in CALLS:
        if e.function == "wrap" and _is_heading_difference(e.args[0]):
            angle = expression_value(e.args[0].lhs, signals, algebra)
            heading = algebra.heading_difference(angle, signals)
            if heading is not None:
                return heading
        return algebra.call(e.function, expression_value(e.args[0], signals, algebra))
    raise algebra.unknown(e)


CALLS = ("abs", "wrap", "sqrt", "norm", "sin", "cos")


def _is_heading_difference(arg: ir.Expr) -> bool:
    """``A - course``: the angle between a heading A and the horizontal velocity."""
    return (isinstance(arg, ir.Binary) and arg.op == "-" and isinstance(arg.rhs, ir.SignalRef)
            and arg.rhs.name == "course")


def speed(algebra: ExpressionAlgebra, velocity: Any, epsilon: float = 0.0) -> Any:
    """|v| [m/s] as sqrt(|v|^2 + epsilon); ``epsilon`` [m^2/s^2] keeps d|v|/dv finite at
    rest where a solver needs it."""
    squares = algebra.sum_squares(velocity)
    return algebra.sqrt(squares + epsilon if epsilon else squares)


def course(algebra: ExpressionAlgebra, v_x: Any, v_y: Any) -> Any:
    """atan2(v_y, v_x) [rad] (0 at rest, the atan2 convention)."""
    return algebra.atan2(v_y, v_x)


def rotor_speed(algebra: ExpressionAlgebra, forces: Any, force_coefficient: float) -> Any:
    """sqrt(xi / c_f) [Hz] of rotor forces xi [N] (c_f in N/Hz^2), 0 for xi < 0."""
    return algebra.sqrt(algebra.fmax(forces, 0.0) / force_coefficient)


class NumpyAlgebra:
    """Exact NumPy values of shape (width, B, L) (or broadcastable to it)."""

    def constant(self, value: float) -> np.ndarray:
        return np.full((1, 1, 1), value)

    def signal(self, signals: Mapping[str, np.ndarray], ref: ir.SignalRef) -> np.ndarray:
        if ref.frame is not None:
            return self._frame_signal(signals, ref)
        if ref.name not in signals:
            raise MonitorError(f"the formula needs signal '{ref.name}', which is not given")
        value = signals[ref.name]
        if ref.component is None:
            return value
        if ref.component >= value.shape[0]:
            raise MonitorError(
                f"signal '{ref.name}' has {value.shape[0]} components; the formula uses "
                f"component {ref.component + 1}"
            )
        return value[ref.component : ref.component + 1]

    def _frame_signal(self, signals: Mapping[str, np.ndarray], ref: ir.SignalRef
                      ) -> np.ndarray:
        missing = [name for name in ref.reads if name not in signals]
        if missing:
            raise MonitorError(f"the formula needs signal '{missing[0]}' (for "
                               f"'{ref.frame.name}.{ref.name}'), which is not given")
        value = frame_signal(self, signals, ref)
        if ref.component is None:
            return value
        return value[ref.component : ref.component + 1]

    def row(self, value: np.ndarray, index: int) -> np.ndarray:
        """Component ``index`` of a vector value, as (B, L)."""
        return value[index]

    def stack(self, rows: Sequence[np.ndarray]) -> np.ndarray:
        """Rows (B, L) (or broadcastable) as one vector value (width, B, L)."""
        return np.stack(np.broadcast_arrays(*rows), axis=0)

    def binary(self, op: str, lhs: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        if op == "/" and np.any(np.asarray(rhs) == 0.0):
            raise DivisionByZero("division by zero")
        with np.errstate(divide="ignore", invalid="ignore"):
            return BINARY_OPERATIONS[op](lhs, rhs)

    def call(self, function: str, arg: np.ndarray) -> np.ndarray:
        if function == "abs":
            return np.abs(arg)
        if function == "wrap":
            return wrap(arg)
        if function == "sqrt":
            return np.sqrt(np.maximum(arg, 0.0))
        if function == "norm":
            return np.sqrt(np.sum(arg * arg, axis=0, keepdims=True))
        if function == "sin":
            return np.sin(arg)
        return np.cos(arg)

    def heading_difference(self, angle: np.ndarray, signals: Mapping[str, np.ndarray]
                           ) -> None:
        return None  # the exact value is wrap(A - course) itself

    def sqrt(self, value: np.ndarray) -> np.ndarray:
        return np.sqrt(value)

    def atan2(self, y: np.ndarray, x: np.ndarray) -> np.ndarray:
        return np.arctan2(y, x)

    def fmax(self, value: np.ndarray, bound: float) -> np.ndarray:
        return np.maximum(value, bound)

    def sum_squares(self, vector: Sequence[np.ndarray]) -> np.ndarray:
        # ((v0^2 + v1^2) + v2^2) into one array, as sum() adds them
        out = np.multiply(vector[0], vector[0])
        for component in vector[1:]:
            square = np.multiply(component, component)
            if square.shape != out.shape:
                out = out + square
            else:
                out += square
        return out

    def unknown(self, e: ir.Expr) -> Exception:
        return MonitorError(f"cannot evaluate {e!r}")


NUMPY = NumpyAlgebra()


def wrap(angle: np.ndarray) -> np.ndarray:
    """mod(angle + pi, 2 pi) - pi [rad] as NumPy's mod gives it. Where angle + pi lies in
    [-2 pi, 4 pi) (the difference of two angles in [-pi, pi]) the mod adds or subtracts
    2 pi once, exactly as fmod does there (Sterbenz), at a fraction of its cost."""
    turn = 2 * np.pi
    out = np.add(angle, np.pi)
    if out.size and -turn <= out.min() and out.max() < 2 * turn:
        np.add(out, turn, out=out, where=out < 0)
        np.subtract(out, turn, out=out, where=out >= turn)
    else:
        np.mod(out, turn, out=out)  # also a nan or inf, which the bounds test rejects
    out -= np.pi
    return out
