"""How a region looks wherever it is drawn (plan.png, flight.png, the 3-D viewer): its
colour, and the named predicate of the mission that reads it, so a legend can say
"beh: stay out of behind" instead of a colour alone."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from stlmission.compiler import ir
from stlmission.compiler.walk import children, predicates

if TYPE_CHECKING:
    from stlmission.mission import Mission

# The paper's regions keep the colours of its figures; the workspace is the scene's edge.
NAMED_COLOURS = {"workspace": "lightgray", "obstacle": "black", "behind": "red",
                 "stop": "orange", "handover": "green"}
# the other regions (e.g. the approach corridors), one colour each in declaration order
OTHER_COLOURS = ("tab:blue", "tab:cyan", "tab:olive", "tab:brown", "tab:pink", "tab:gray",
                 "tab:purple", "gold")


@dataclass(frozen=True, slots=True)
class RegionStyle:
    """A region's colour (a matplotlib colour name) and the predicate that reads it.

    Attributes:
        region: The region's name.
        colour: Its colour, the same in every figure and in the viewer.
        predicate: The name of the first, smallest named definition reading the region
            (``pr`` for a corridor of ``pr := ... or ...``, not ``approach``), or None.
        inside: True where that predicate keeps the vehicle in the region, False where it
            keeps it out (``position outside behind``, or the left side of an ``->``).
        whole: True when the predicate is this region's test alone (``beh := position
            outside behind``), False when the test is one term of it (a corridor of ``pr``).
    """

    region: str
    colour: str
    predicate: str | None
    inside: bool
    whole: bool = True

    @property
    def label(self) -> str:
        """The legend text: ``"beh: stay out of behind"``, ``"region behind"`` without a
        predicate."""
        if self.predicate is None:
            return f"region {self.region}"
        name = self.predicate if self.whole else f"{self.predicate} (a term)"
        return f"{name}: {'stay in' if self.inside else 'stay out of'} {self.region}"


def region_styles(mission: Mission) -> dict[str, RegionStyle]:
    """The style of every region of ``mission``, in declaration order."""
    readers = _readers(mission.ir)
    others = iter(OTHER_COLOURS * (1 + len(mission.ir.regions) // len(OTHER_COLOURS)))
    styles: dict[str, RegionStyle] = {}
    for region in mission.ir.regions:
        colour = NAMED_COLOURS.get(region.name) or next(others)
        predicate, inside, whole = readers.get(region.name, (None, True, True))
        styles[region.name] = RegionStyle(region.name, colour, predicate, inside, whole)
    return styles


def _readers(mission: ir.Mission) -> dict[str, tuple[str, bool, bool]]:
    """region -> (the definition reading it, whether it keeps the vehicle inside, whether
    the region's test is the whole definition): among
    the definitions reading a region the one with the fewest predicates wins (``pr`` over
    ``approach``, which repeats pr), declaration order breaking ties."""
    found: dict[str, tuple[int, str, bool]] = {}
    for definition in mission.definitions:
        size = len(predicates(definition.formula))
        for region, inside in _regions_read(definition.formula):
            if region not in found or size < found[region][0]:
                found[region] = (size, definition.name, inside)
    return {region: (name, inside, size == 1)
            for region, (size, name, inside) in found.items()}


def _regions_read(formula: ir.Formula, negated: bool = False) -> list[tuple[str, bool]]:
    """(region, inside) of every ``in`` predicate of ``formula``; inside is False under
    an odd number of negations (``outside`` is ``not in``; ``a -> b`` is ``not a or b``)."""
    if isinstance(formula, ir.InRegion):
        return [(formula.region, not negated)]
    if isinstance(formula, ir.Not):
        return _regions_read(formula.arg, not negated)
    if isinstance(formula, ir.Implies):
        return _regions_read(formula.lhs, not negated) + _regions_read(formula.rhs, negated)
    return [found for child in children(formula) for found in _regions_read(child, negated)]
