"""Physical dimensions and units of the mission language, and the dimension rules of
arithmetic on them. Values are stored in SI; see docs/language.md ("Units").
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from stlmission.compiler.language.errors import SourceSpan, UnitMismatchError


@dataclass(frozen=True, slots=True)
class Dimension:
    """Exponents of length [m], time [s], angle [rad] and mass [kg]."""

    length: int = 0
    time: int = 0
    angle: int = 0
    mass: int = 0

    def __mul__(self, other: Dimension) -> Dimension:
        return Dimension(
            self.length + other.length,
            self.time + other.time,
            self.angle + other.angle,
            self.mass + other.mass,
        )

    def __truediv__(self, other: Dimension) -> Dimension:
        return self * other ** -1

    def __pow__(self, exponent: int) -> Dimension:
        return Dimension(
            self.length * exponent,
            self.time * exponent,
            self.angle * exponent,
            self.mass * exponent,
        )

    def describe(self) -> str:
        """A plain word for the dimension ("a time", "a length"), else its SI unit."""
        name = _DIMENSION_NAMES.get(self)
        if name is not None:
            return name
        return f"a quantity in {si_unit(self)}"


DIMENSIONLESS = Dimension()
LENGTH = Dimension(length=1)
TIME = Dimension(time=1)
ANGLE = Dimension(angle=1)
MASS = Dimension(mass=1)
VELOCITY = LENGTH / TIME
ACCELERATION = LENGTH / TIME**2
FREQUENCY = TIME**-1
ANGULAR_VELOCITY = ANGLE / TIME
FORCE = MASS * LENGTH / TIME**2
TORQUE = FORCE * LENGTH

_DIMENSION_NAMES: dict[Dimension, str] = {
    DIMENSIONLESS: "a plain number",
    LENGTH: "a length",
    TIME: "a time",
    ANGLE: "an angle",
    MASS: "a mass",
    VELOCITY: "a velocity",
    ACCELERATION: "an acceleration",
    FREQUENCY: "a frequency",
    ANGULAR_VELOCITY: "an angular velocity",
    FORCE: "a force",
    TORQUE: "a torque",
}

# Unit symbol -> (dimension, factor into SI). The printer uses the first symbol listed
# for a dimension as its canonical unit.
UNIT_SYMBOLS: dict[str, tuple[Dimension, float]] = {
    "m": (LENGTH, 1.0),
    "cm": (LENGTH, 0.01),
    "mm": (LENGTH, 0.001),
    "s": (TIME, 1.0),
    "ms": (TIME, 0.001),
    "min": (TIME, 60.0),
    "rad": (ANGLE, 1.0),
    "deg": (ANGLE, math.pi / 180.0),
    "kg": (MASS, 1.0),
    "Hz": (FREQUENCY, 1.0),
    "N": (FORCE, 1.0),
}

_CANONICAL_UNITS: dict[Dimension, str] = {
    LENGTH: "m",
    TIME: "s",
    ANGLE: "rad",
    MASS: "kg",
    VELOCITY: "m/s",
    ACCELERATION: "m/s^2",
    FREQUENCY: "Hz",
    ANGULAR_VELOCITY: "rad/s",
    FORCE: "N",
    TORQUE: "N*m",
}

_FACTOR = re.compile(r"([A-Za-z]+)(?:\^(-?\d+))?")


class UnitError(ValueError):
    """A unit symbol or unit expression the language does not know. ``symbol`` is the
    unknown part and ``offset`` where it starts in the unit's text (for the caret)."""

    def __init__(self, message: str, symbol: str | None = None, offset: int = 0):
        super().__init__(message)
        self.symbol = symbol
        self.offset = offset


def unknown_unit_message(symbol: str) -> str:
    """The sentence for a unit symbol the language does not know, listing those it does."""
    known = list(UNIT_SYMBOLS)
    return f"unknown unit '{symbol}'; the units are {', '.join(known[:-1])} and {known[-1]}"


def unknown_unit(symbol: str, span: SourceSpan, hint: str | None = None) -> UnitMismatchError:
    """The error for an unknown unit symbol at ``span``."""
    return UnitMismatchError(span, unknown_unit_message(symbol), hint)


def parse_unit(text: str) -> tuple[Dimension, float]:
    """Dimension and SI factor of a unit expression such as ``m/s^2`` or ``deg``; a
    `UnitError` names the first symbol the language does not know."""
    numerator, _, denominator = text.partition("/")
    dimension, factor = _product(numerator, 0)
    if denominator:
        den_dimension, den_factor = _product(denominator, len(numerator) + 1)
        dimension, factor = dimension / den_dimension, factor / den_factor
    return dimension, factor


def _product(text: str, offset: int) -> tuple[Dimension, float]:
    """``text`` (a product such as ``N*m``) starts at ``offset`` of the whole unit."""
    dimension, factor = DIMENSIONLESS, 1.0
    for part in text.split("*"):
        symbol = part.strip()
        start = offset + part.find(symbol) if symbol else offset
        match = _FACTOR.fullmatch(symbol)
        if match is None or match.group(1) not in UNIT_SYMBOLS:
            unknown = match.group(1) if match is not None else symbol
            raise UnitError(unknown_unit_message(unknown), unknown, start)
        base, base_factor = UNIT_SYMBOLS[match.group(1)]
        exponent = int(match.group(2) or 1)
        dimension = dimension * base**exponent
        factor *= base_factor**exponent
        offset += len(part) + 1
    return dimension, factor


def si_unit(dimension: Dimension) -> str:
    """The canonical SI unit text of a dimension, '' for a plain number."""
    if dimension in _CANONICAL_UNITS:
        return _CANONICAL_UNITS[dimension]
    parts_num: list[str] = []
    parts_den: list[str] = []
    for symbol, exponent in (
        ("kg", dimension.mass),
        ("m", dimension.length),
        ("rad", dimension.angle),
        ("s", dimension.time),
    ):
        if exponent == 0:
            continue
        target = parts_num if exponent > 0 else parts_den
        power = abs(exponent)
        target.append(symbol if power == 1 else f"{symbol}^{power}")
    if not parts_num and not parts_den:
        return ""
    text = "*".join(parts_num) or "1"
    if parts_den:
        text += "/" + "*".join(parts_den)
    return text


def format_quantity(value: float, dimension: Dimension) -> str:
    """Mission-language text of an SI value, e.g. ``0.4 m/s``.

    Values print in SI units with ``repr`` precision (angles in rad, not deg) so that
    parsing the text back gives the identical float.
    """
    unit = si_unit(dimension)
    return f"{_number(value)} {unit}" if unit else _number(value)


DISPLAY_DIGITS = 6  # significant digits of a value shown to a user (not for round trips)


def display_quantity(value: float, dimension: Dimension) -> str:
    """An SI value as a user reads it: at most ``DISPLAY_DIGITS`` significant digits,
    angles in degrees, e.g. ``0.3 m/s`` (not ``0.30000000000000004 m/s``), ``30 deg``."""
    if dimension == ANGLE:
        value, unit = math.degrees(value), "deg"
    else:
        unit = si_unit(dimension)
    text = f"{value:.{DISPLAY_DIGITS}g}"
    text = "0" if text == "-0" else text
    return f"{text} {unit}" if unit else text


def _number(value: float) -> str:
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


# ----------------------------------------------------------------------------- dimension rules
# ``None`` stands for a bare zero, which fits any dimension.


def same_dimension(a: Dimension | None, b: Dimension | None, span: SourceSpan,
                   verb: str) -> Dimension | None:
    """The common dimension of two operands of + or -, else an error at ``span``."""
    if a is None:
        return b
    if b is None or a == b:
        return a
    raise UnitMismatchError(span, f"cannot {verb} {a.describe()} and {b.describe()}")


def product_dimension(a: Dimension | None, b: Dimension | None, op: str) -> Dimension | None:
    """The dimension of ``a * b`` or ``a / b``."""
    if a is None or b is None:
        return None if op == "*" else a
    return a * b if op == "*" else a / b


def sqrt_dimension(dimension: Dimension | None, span: SourceSpan) -> Dimension | None:
    """The dimension of a square root: every exponent halved, else an error at ``span``."""
    if dimension is None:
        return None
    exponents = (dimension.length, dimension.time, dimension.angle, dimension.mass)
    if any(e % 2 for e in exponents):
        raise UnitMismatchError(span, f"cannot take the square root of {dimension.describe()}")
    return Dimension(*(e // 2 for e in exponents))


def example_unit(dimension: Dimension) -> str:
    """A unit to suggest in an error: the SI unit (``m/s`` for a velocity, ``Hz``, ``N*m``),
    but degrees for an angle (``deg``, ``deg/s``), as angles are written: the number a
    user gave without a unit (``rpy (0, 0, 90)``) is meant in degrees, and ``90 rad`` is
    not a right angle."""
    unit = si_unit(dimension)
    if not unit:
        return "(no unit)"
    return re.sub(r"\brad\b", "deg", unit) if dimension.angle == 1 else unit


def number_text(value: float) -> str:
    """A number as error messages show it (``%g``)."""
    return f"{value:g}"
