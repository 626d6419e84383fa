"""The sizes a mission may have: beyond them the front end answers with an error that
names the figure, rather than running out of memory, time or Python's recursion limit.

The depth limit is chosen so that every backend (normalisation, the NumPy evaluator, the
margins witness, the CasADi walks, unparse, hashing) handles a formula nested that deep
under Python's default recursion limit (1000 frames), with room for the caller's frames.
"""

from __future__ import annotations

MAX_FILE_BYTES = 1_000_000  # a mission or included file [bytes]
MAX_LINE_CHARACTERS = 100_000  # one line of a mission file [characters]
MAX_DEPTH = 100  # nesting of one formula or expression [levels]
MAX_SAMPLES = 1_000_000  # samples of the trajectory (horizon / step + 1)
MAX_COORDINATE = 1e6  # |a coordinate| of a region, frame or start position [m]
MIN_SCALE = 1e-12  # of a predicate's `scale`, in SI units (a margin is divided by it)
MIN_NORMAL_COMPONENT = 1e-9  # of a polytope's unit face normal, unless 0
