"""The exact windows before issue 17, kept only so that bench_robustness can time them
beside today's in the same run, both with SciPy's min/max filters for always/eventually:
`RecursionExact`, until by one pass per sample of the window (the recursion issue 17
describes; 2df25d0's release, 1f7c985's until on small batches), and `DoublingExact`, until
by log2(width) doubling passes on large batches (2df25d0 and 1f7c985); and
`previous_robustness`, the walk as it was then, every subformula on every sample."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d

from stlmission.compiler.semantics.algebras import ExactSemantics, shift
from stlmission.compiler.semantics.evaluator import Evaluator, hold
from stlmission.compiler.semantics.trajectory import mission_signals
from stlmission.compiler.walk import formula_horizon
from stlmission.mission import Mission

IN_CACHE = 1 << 16  # trace elements that stay in a core's cache (1f7c985's dispatch)


def previous_robustness(mission: Mission, batch: dict[str, np.ndarray],
                        semantics: ExactSemantics) -> np.ndarray:
    """The spec's robustness on a batch of trajectories (no batch of poses), (K,)."""
    signals, _ = mission_signals(mission.compiled, batch)
    length = next(iter(signals.values())).shape[2]
    pad = max(0, formula_horizon(mission.formula, 1.0) - (length - 1))
    padded = {name: hold(v, pad) for name, v in signals.items()}
    evaluator = Evaluator(padded, mission.compiled.regions, mission.frame_poses(), semantics)
    return np.array(np.broadcast_to(evaluator.formula(mission.formula),
                                    (evaluator.batch, length + pad))[:, 0])


class RecursionExact(ExactSemantics):
    """Exact robustness with 2df25d0's windows."""

    def window_min(self, trace: np.ndarray, lo: int, hi: int, samples: int | None = None
                   ) -> np.ndarray:
        width = hi - lo + 1
        if width > 1:
            trace = minimum_filter1d(trace, width, axis=1, mode="nearest", origin=-(width // 2))
        return shift(trace, lo)

    def window_max(self, trace: np.ndarray, lo: int, hi: int, samples: int | None = None
                   ) -> np.ndarray:
        width = hi - lo + 1
        if width > 1:
            trace = maximum_filter1d(trace, width, axis=1, mode="nearest", origin=-(width // 2))
        return shift(trace, lo)

    def fast_until(self, lhs: np.ndarray, rhs: np.ndarray, width: int,
                   samples: int | None = None) -> np.ndarray:
        return recursive_until(lhs, rhs, width)

    def fast_release(self, lhs: np.ndarray, rhs: np.ndarray, width: int,
                     samples: int | None = None) -> np.ndarray:
        return -self.fast_until(-lhs, -rhs, width)


class DoublingExact(RecursionExact):
    """Exact robustness with 1f7c985's windows."""

    def fast_until(self, lhs: np.ndarray, rhs: np.ndarray, width: int,
                   samples: int | None = None) -> np.ndarray:
        if lhs.shape[0] == 1 or lhs.shape[0] < rhs.shape[0] or lhs.size > IN_CACHE:
            return doubling_until(self, lhs, rhs, width)
        return recursive_until(lhs, rhs, width)


def recursive_until(lhs: np.ndarray, rhs: np.ndarray, width: int) -> np.ndarray:
    """U_j(k) = min(lhs(k), max(rhs(k), U_{j-1}(k+1))) in two preallocated buffers."""
    shape = np.broadcast_shapes(lhs.shape, rhs.shape)
    out = np.empty(shape)
    np.minimum(lhs, rhs, out=out)
    buffer = np.empty(shape)
    for _ in range(width):
        buffer[:, :-1] = out[:, 1:]
        buffer[:, -1] = out[:, -1]
        np.maximum(buffer, rhs, out=buffer)
        np.minimum(buffer, lhs, out=buffer)
        out, buffer = buffer, out
    return out


def doubling_until(exact: RecursionExact, lhs: np.ndarray, rhs: np.ndarray, width: int
                   ) -> np.ndarray:
    """Exact ``lhs until[0, width] rhs`` in O(log width) passes.

    U_d(k) = max over k' in [k, k+d] of min(rhs(k'), min over [k, k'] of lhs). Two
    windows join exactly: U_{c+d}(k) = max(U_c(k), min(G[0, c-1] lhs (k), U_d(k + c))),
    so from U_0, U_1, U_3, U_7, ... (U_{2d+1} joins U_d with itself) U_width is built by
    the binary digits of width + 1 (joining widths c and d gives c + d + 1).
    """
    power, power_width = np.minimum(lhs, rhs), 0  # U_0
    result, result_width = None, 0
    remaining = width + 1
    while True:
        if remaining & 1:
            if result is None:
                result, result_width = power, power_width
            else:
                prefix = exact.window_min(lhs, 0, result_width)
                joined = np.minimum(prefix, shift(power, result_width + 1))
                result = np.maximum(result, joined)
                result_width += power_width + 1
        remaining >>= 1
        if not remaining:
            break
        prefix = exact.window_min(lhs, 0, power_width)
        power = np.maximum(power, np.minimum(prefix, shift(power, power_width + 1)))
        power_width = 2 * power_width + 1
    return result
