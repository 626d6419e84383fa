"""Uncertainty levels and seeded Gaussian draws of frame poses (position [m], roll, pitch,
yaw [rad], independent per axis; R = Rz Ry Rx, frame to world)."""

from __future__ import annotations

import copy
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrices

# Paper eq. humanPoses: x and y position variances [m^2] of the four levels (z: 0), and the
# attitude's variance; its means are the paper's worker's (the origin, attitude (0.07, 0.07,
# 0.09) rad, which specs/handover.stl declares), so a mission's levels keep its own means
PAPER_POSITION_VARIANCES: tuple[float, ...] = (0.125, 0.25, 0.5, 0.75)
PAPER_RPY_VARIANCE: tuple[float, float, float] = (0.09, 0.09, 0.52)  # [rad^2]


def sample_frame_poses(
    uncertainty: ir.FrameUncertainty, K: int, rng: np.random.Generator
) -> FramePose:
    """Draw K poses of ``uncertainty.frame`` from its diagonal Gaussian.

    Position [m] ~ N(position_mean, diag(position_variance [m^2])) and roll, pitch, yaw
    [rad] ~ N(rpy_mean, diag(rpy_variance [rad^2])), all independent, world frame. The
    draw order is fixed (positions (K, 3) first, then angles (K, 3)), so a seeded
    generator gives reproducible poses. Returns a `FramePose` with position (K, 3) and
    rotation (K, 3, 3) = Rz Ry Rx of the drawn angles.
    """
    if isinstance(K, bool) or not isinstance(K, int | np.integer) or K < 1:
        raise ValueError(f"K must be a positive integer number of realisations, got {K!r}")
    pos_sd = _std(uncertainty.position_variance, "position variance")
    rpy_sd = _std(uncertainty.rpy_variance, "rpy variance")
    position = np.asarray(uncertainty.position_mean, float) + rng.standard_normal((K, 3)) * pos_sd
    rpy = np.asarray(uncertainty.rpy_mean, float) + rng.standard_normal((K, 3)) * rpy_sd
    return FramePose(position, rotation_matrices(rpy))


def _std(variance: Sequence[float], what: str) -> np.ndarray:
    values = np.asarray(variance, dtype=float)
    if values.shape != (3,) or not np.all(np.isfinite(values)) or np.any(values < 0):
        raise ValueError(f"the {what} must be three finite non-negative numbers, got {variance}")
    return np.sqrt(values)


def sample_rpy(pose: FramePose) -> np.ndarray:
    """Recover (K, 3) roll, pitch, yaw from Rz Ry Rx rotations (|pitch| < pi/2)."""
    R = pose.rotation
    roll = np.arctan2(R[:, 2, 1], R[:, 2, 2])
    pitch = -np.arcsin(np.clip(R[:, 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    return np.stack([roll, pitch, yaw], axis=1)


@dataclass(frozen=True)
class RiskLevel:
    """One uncertainty level: a name and the frame uncertainties it samples."""

    name: str
    uncertainties: tuple[ir.FrameUncertainty, ...]


def frame_uncertainty(mission: ir.Mission, frame: str) -> ir.FrameUncertainty:
    """The uncertainty ``mission`` declares for ``frame``, else the frame's nominal pose
    with zero variances; ValueError naming the frames when it has none of that name."""
    for declared in mission.uncertainties:
        if declared.frame == frame:
            return declared
    for nominal in mission.frames:
        if nominal.name == frame:
            return ir.FrameUncertainty(frame, nominal.position, (0.0, 0.0, 0.0), nominal.rpy,
                                       (0.0, 0.0, 0.0))
    names = ", ".join(f.name for f in mission.frames) or "none"
    raise ValueError(f"the mission has no frame '{frame}' (its frames: {names})")


def paper_levels(base: ir.FrameUncertainty) -> tuple[RiskLevel, ...]:
    """The paper's four levels (eq. humanPoses) of ``base``'s frame: x, y position variance
    0.125, 0.25, 0.5, 0.75 m^2 (z: 0) and attitude variance (0.09, 0.09, 0.52) rad^2,
    about ``base``'s means (`frame_uncertainty`: the paper's worker declares the origin and
    attitude (0.07, 0.07, 0.09) rad)."""
    return tuple(
        RiskLevel(f"p{i}_hum", (replace(base, position_variance=(v, v, 0.0),
                                        rpy_variance=PAPER_RPY_VARIANCE),))
        for i, v in enumerate(PAPER_POSITION_VARIANCES, start=1)
    )


def with_position_variance(
    uncertainty: ir.FrameUncertainty, variance: Sequence[float]
) -> ir.FrameUncertainty:
    """``uncertainty`` with its position variance [m^2] replaced."""
    return replace(uncertainty, position_variance=tuple(float(v) for v in variance))


def pose_chunks(
    uncertainties: Sequence[ir.FrameUncertainty], K: int, rng: np.random.Generator, chunk: int
) -> Iterator[tuple[int, dict[str, FramePose]]]:
    """The draws of `sample_frame_poses` for each uncertainty in turn (the stream of one
    generator: frame 1's positions (K, 3), its angles (K, 3), then frame 2's...), ``chunk``
    poses at a time: yields ``(first sample index, frame -> FramePose of that chunk)``.

    Equal, value for value, to drawing all K at once: every block of 3K normals gets its
    own copy of the generator, advanced to where that block starts, and consecutive draws
    of a NumPy Generator continue one stream.
    """
    if isinstance(K, bool) or not isinstance(K, int | np.integer) or K < 1:
        raise ValueError(f"K must be a positive integer number of realisations, got {K!r}")
    if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 1:
        raise ValueError(f"chunk must be a positive integer, got {chunk!r}")
    if chunk >= K:
        yield 0, {u.frame: sample_frame_poses(u, int(K), rng) for u in uncertainties}
        return
    blocks = 2 * len(uncertainties)
    cursors: list[np.random.Generator] = []
    for block in range(blocks):
        cursors.append(copy.deepcopy(rng))
        if block + 1 < blocks:
            for start in range(0, K, chunk):  # advance past this block, chunk by chunk
                rng.standard_normal((min(chunk, K - start), 3))
    spreads = [(_std(u.position_variance, "position variance"),
                _std(u.rpy_variance, "rpy variance")) for u in uncertainties]
    for start in range(0, K, chunk):
        n = min(chunk, K - start)
        poses: dict[str, FramePose] = {}
        for i, (u, (pos_sd, rpy_sd)) in enumerate(zip(uncertainties, spreads, strict=True)):
            position = (np.asarray(u.position_mean, float)
                        + cursors[2 * i].standard_normal((n, 3)) * pos_sd)
            rpy = (np.asarray(u.rpy_mean, float)
                   + cursors[2 * i + 1].standard_normal((n, 3)) * rpy_sd)
            poses[u.frame] = FramePose(position, rotation_matrices(rpy))
        yield start, poses
