"""The big-M MILP's release (`milp_encoding.MilpEncoder`): the dual of its until
recursion, so that ``not (a until b)`` constrains the MILP exactly like the exact
semantics (`semantics.evaluator.Evaluator._release`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from stlmission.compiler import ir

if TYPE_CHECKING:
    from stlmission.compiler.planning.milp_encoding import MilpEncoder


def encode_release(encoder: MilpEncoder, f: ir.Release, T: np.ndarray, z) -> None:
    """Rows making ``z`` (L indicators of ``f``) > 0 at the samples T imply that ``f``
    holds with margin r there.

    The exact semantics: min over k' in [k+a, k+b] of max(rhs(k'), max over [k, k'] of
    lhs), computed as R_0 = max(lhs, rhs), R_j(k) = max(lhs(k), min(rhs(k), R_{j-1}(k+1)))
    and, with a > 0, max(F[0, a-1] lhs, R_{b-a}(k + a)). Here max becomes a sum of
    indicators and min a common upper bound (as the until's, `MilpEncoder._until`): level
    j at sample S stands for R_j(S), the window [S, S + j]; samples past the last one are
    the last one held (`clip`), as in the exact semantics."""
    lo, hi = f.interval.lo, f.interval.hi
    lhs, rhs = encoder.var(f.lhs), encoder.var(f.rhs)
    previous = None
    for j in range(0, hi - lo + 1):
        S = encoder.clip(T + hi - j)
        level = encoder.indicators(encoder.L)
        if previous is None:
            encoder.add(level[S] <= lhs[S] + rhs[S])
        else:
            both = encoder.indicators(encoder.L)  # <= min(rhs(S), R_{j-1}(S + 1))
            encoder.add(both[S] <= rhs[S])
            encoder.add(both[S] <= previous[encoder.clip(S + 1)])
            encoder.add(level[S] <= lhs[S] + both[S])
        previous = level
    delayed = previous[encoder.clip(T + lo)]
    for j in range(lo):  # lhs anywhere in [k, k + a - 1] releases the whole window
        delayed = delayed + lhs[encoder.clip(T + j)]
    encoder.add(z[T] <= delayed)
