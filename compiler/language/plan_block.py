"""The plan block: objective weight, robustness floor, smoothing, method and planner
options (checked against `PlannerOptions`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from stlmission.compiler import ir
from stlmission.compiler.language import syntax as s
from stlmission.compiler.language.constants import Constants
from stlmission.compiler.language.errors import (
    DuplicateNameError,
    MissionError,
    ParamOverrideError,
    TypeMismatchError,
    unknown_name,
)
from stlmission.compiler.language.units import DIMENSIONLESS
from stlmission.compiler.planning.options import PlannerOptions

_OBJECTIVE_TERMS = {"energy", "robustness"}
_METHODS = {"exact", "smooth"}
_KIND_WORDS = {bool: "true or false", int: "a whole number", float: "a number", str: "a name"}

OptionValue = bool | int | float | str


@dataclass
class PlanBlock:
    """Resolves a `plan` declaration; its constants may name params."""

    constants: Constants

    def plan(self, declaration: s.PlanDecl | None) -> ir.PlanSpec:
        if declaration is None:
            return ir.PlanSpec()
        settings: dict[str, object] = {}
        options: dict[str, tuple[s.OptionItem, OptionValue]] = {}
        for item in declaration.items:
            match item:
                case s.Minimize(objective=objective):
                    settings["energy_weight"] = self._objective(objective)
                case s.Kappa(value=value):
                    settings["kappa"] = self.constants.quantity(value, DIMENSIONLESS, "kappa")
                case s.Smoothing(value=value):
                    smoothing = self.constants.quantity(value, DIMENSIONLESS,
                                                        "the smoothing parameter")
                    if smoothing <= 0:
                        raise MissionError(item.span, "the smoothing parameter must be > 0")
                    settings["smoothing"] = smoothing
                case s.Method(method=method):
                    if method not in _METHODS:
                        raise MissionError(
                            item.span, f"unknown method '{method}': use exact or smooth"
                        )
                    settings["method"] = method
                case s.OptionItem():
                    if item.name in options:
                        first = options[item.name][0].span
                        raise DuplicateNameError(
                            item.name_span, f"option '{item.name}' is already set at "
                            f"{first.line}:{first.column}"
                        )
                    options[item.name] = (item, self._option(item))
        settings["options"] = tuple((name, value) for name, (_, value) in options.items())
        return ir.PlanSpec(**settings)

    # -- options ----------------------------------------------------------------------
    def _option(self, item: s.OptionItem) -> OptionValue:
        """The value of ``option NAME = VALUE``, of the option's type."""
        names = PlannerOptions.names()
        if item.name not in names:
            raise unknown_name(item.name, item.name_span, "planner option", names)
        kind = PlannerOptions.kind(item.name)
        value = self._option_value(item.value, item.name, kind)
        try:
            PlannerOptions().with_settings({item.name: value})
        except ValueError as error:
            raise MissionError(item.value.span, str(error)) from None
        return value

    def _option_value(self, node: s.Node, name: str, kind: type) -> OptionValue:
        wrong = TypeMismatchError(node.span, f"option '{name}' takes {_KIND_WORDS[kind]}")
        if isinstance(node, s.Bool):
            if kind is not bool:
                raise wrong
            return node.value
        if isinstance(node, s.Name):
            if kind is not str:
                raise wrong
            return node.name
        if kind not in (int, float):
            raise wrong
        number = self.constants.quantity(node, DIMENSIONLESS, f"option '{name}'")
        if kind is float:
            return float(number)
        if number != int(number):
            raise wrong
        return int(number)

    # -- objective --------------------------------------------------------------------
    def _objective(self, node: s.Node) -> float:
        """The energy weight w of ``minimize w * energy - robustness``."""
        terms = self._linear(node)
        robustness = terms.get("robustness", 0.0)
        if robustness >= 0 or set(terms) - _OBJECTIVE_TERMS:
            raise MissionError(
                node.span,
                "the objective must read `w * energy - robustness` (or `-robustness`)",
            )
        weight = terms.get("energy", 0.0) / -robustness
        if not (math.isfinite(weight) and weight >= 0.0):
            # a negative weight would maximise the energy: refused, as `-w -1` is
            sentence = f"the energy weight must be a finite number >= 0, got {weight:g}"
            overridden = [name for name in _names(node) if name in self.constants.overrides
                          and isinstance(self.constants.params.get(name), s.ParamDecl)]
            if overridden:  # the value came from `--set`: name the flag at the param
                name = overridden[0]
                raise ParamOverrideError(
                    self.constants.params[name].name_span,
                    f"--set {name}={self.constants.overrides[name]}: {sentence}")
            raise MissionError(node.span, f"{sentence} (the objective reads "
                               "`w * energy - robustness`)")
        return weight

    def _linear(self, node: s.Node) -> dict[str, float]:
        """The objective as term -> coefficient; anything else is the term "other"."""
        match node:
            case s.Name(name=name) if name in _OBJECTIVE_TERMS:
                return {name: 1.0}
            case s.UnaryOp(op="-", arg=arg):
                return {k: -v for k, v in self._linear(arg).items()}
            case s.BinaryOp(op="+" | "-"):
                lhs, rhs = self._linear(node.lhs), self._linear(node.rhs)
                sign = 1.0 if node.op == "+" else -1.0
                return {k: lhs.get(k, 0.0) + sign * rhs.get(k, 0.0) for k in lhs | rhs}
            case s.BinaryOp(op="*"):
                for factor, term in ((node.lhs, node.rhs), (node.rhs, node.lhs)):
                    if not _mentions_objective(factor):
                        weight = self.constants.quantity(factor, DIMENSIONLESS,
                                                         "an objective weight")
                        return {k: weight * v for k, v in self._linear(term).items()}
        return {"other": 1.0}


def _names(node: s.Node) -> list[str]:
    """The names an expression reads, in the order written."""
    if isinstance(node, s.Name):
        return [node.name]
    return [name for child in (getattr(node, "lhs", None), getattr(node, "rhs", None),
                               getattr(node, "arg", None)) if child is not None
            for name in _names(child)]


def _mentions_objective(node: s.Node) -> bool:
    if isinstance(node, s.Name):
        return node.name in _OBJECTIVE_TERMS
    return any(
        _mentions_objective(child)
        for child in (getattr(node, "lhs", None), getattr(node, "rhs", None),
                      getattr(node, "arg", None))
        if child is not None
    )
