"""stlmission: plan, verify and stress-test STL missions for aerial robots.

The public entry points: `load_mission` (a `.stl` file -> `Mission`), `parse_formula` and
`robustness` for monitoring plain signals.
"""

from importlib.metadata import version

from stlmission.compiler.language.errors import MissionError
from stlmission.compiler.language.frontend import parse_formula
from stlmission.compiler.planning.prefix import Prefix
from stlmission.compiler.semantics.robustness import SmoothSemantics, robustness
from stlmission.mission import Mission, load_mission

# pyproject.toml's, as installed: one source, so records and the plan cache's keys (which
# a new version invalidates) name the code that made them
__version__ = version("stlmission")
__all__ = ["Mission", "MissionError", "Prefix", "SmoothSemantics", "load_mission", "parse_formula",
           "robustness", "__version__"]
