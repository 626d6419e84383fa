"""The human attitude of a risk level, in either of the paper's readings (issue 15 part 1):
``sampled`` draws roll, pitch, yaw from the level's Gaussian (the mission's or eq.
humanPoses' declaration), ``mean`` holds them at their mean, ``zero`` at 0 rad."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

from stlmission.compiler import ir
from stlmission.experiments.risk.sampling import RiskLevel

ATTITUDES: tuple[str, ...] = ("sampled", "mean", "zero")
SAMPLED = "sampled"

_NO_SPREAD = (0.0, 0.0, 0.0)


def held_attitude(uncertainty: ir.FrameUncertainty, attitude: str) -> ir.FrameUncertainty:
    """``uncertainty`` with its roll, pitch, yaw [rad] read as ``attitude``.

    The draws are unchanged in number and order (a zero variance scales the normals to
    nothing), so for one seed the positions are the same under every reading.
    """
    if attitude == SAMPLED:
        return uncertainty
    if attitude == "mean":
        return replace(uncertainty, rpy_variance=_NO_SPREAD)
    if attitude == "zero":
        return replace(uncertainty, rpy_mean=_NO_SPREAD, rpy_variance=_NO_SPREAD)
    raise ValueError(f"attitude must be one of {', '.join(ATTITUDES)}, got {attitude!r}")


def attitude_levels(levels: Sequence[RiskLevel], attitude: str) -> list[RiskLevel]:
    """Every level with every frame's attitude read as ``attitude`` (names kept)."""
    return [RiskLevel(level.name, tuple(held_attitude(u, attitude) for u in level.uncertainties))
            for level in levels]


def attitude_reading(attitude: str, levels: Sequence[RiskLevel]) -> str:
    """What risk.parquet's `attitude` says of ``levels`` run under the reading
    ``attitude``: "mean" also when "sampled" meets no attitude spread (every frame's rpy
    variance 0: `--rpy-cov 0,0,0`, or a mission that declares none), whose draws are
    then exactly those of "mean"."""
    spread = any(any(v > 0.0 for v in u.rpy_variance)
                 for level in levels for u in level.uncertainties)
    return "mean" if attitude == SAMPLED and not spread else attitude
