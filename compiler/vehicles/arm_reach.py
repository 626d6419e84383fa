"""Where a frame on an articulated vehicle's arm can be relative to the root link's origin:
the forward kinematics of its chain over the joint box, and outer bounds of that reach for
a LEVEL root at ANY yaw, in world axes (the point-mass MILP plans the root's position and
such a bounded offset per sample for the frame's point, docs/vehicles.md).

With o(q) the frame's offset in root axes and q in the URDF's joint limits, a level root
turned by yaw psi puts the frame at d = Rz(psi) o(q). Over every psi, the reach is the
solid of revolution of the set of (rho, z) = (|(o_x, o_y)|, o_z), and its support in a
direction u = (u_h cos phi, u_h sin phi, u_z) is

    h(u) = max_q  |u_h| rho(q) + u_z o_z(q)        (the same for every azimuth phi),

so the outer polytope {d : u . d <= h(u)} over a set of directions contains the reach:
`reach_polytope` uses `AZIMUTHS` x `ELEVATIONS` plus straight up and down; `reach_box`
is the polytope of the six axis directions. Each h(u) is found by sampling the joint box
on a grid (`GRID_POINTS`) and polishing the best grid point with bounded quasi-Newton
steps (L-BFGS-B), then widened by `REACH_MARGIN`: the true maximum unless a better local
maximum hides between grid points, which the margin and the grid's density make a
non-issue for arms of a few joints; the tests check both bounds against FK samples with
hypothesis.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import lru_cache

import numpy as np
from scipy.optimize import minimize

from stlmission.compiler import ir
from stlmission.compiler.semantics.arm_frame_signals import arm_frame_signal
from stlmission.compiler.semantics.expressions import NUMPY

__all__ = ["arm_offsets", "chain_limits", "reach_box", "reach_polytope"]

GRID_POINTS = 4096  # FK samples over the joint box (per support value)
REACH_MARGIN = 1e-3  # [m] the bounds' widening beyond the extrema found
AZIMUTHS = 8  # horizontal directions of the polytope's faces
ELEVATIONS = np.radians([-60.0, -30.0, 0.0, 30.0, 60.0])  # their elevations [rad]


def arm_offsets(point: ir.ArmPoint, angles: Mapping[str, np.ndarray],
                euler: np.ndarray | None = None) -> np.ndarray:
    """The frame's offsets [m] (3, n) from the root link's origin, in world axes for a root
    at ``euler`` (roll, pitch, yaw [rad], (3, n) or (3,); None: level at yaw 0, i.e. in root
    axes), for ``angles`` (joint name -> angles [rad], (n,) each) of its chain's joints."""
    rows = {link.joint: np.atleast_1d(np.asarray(angles[link.joint], dtype=float))
            for link in point.chain}
    n = np.broadcast(*rows.values(), np.zeros(1)).shape[0]
    turned = np.zeros((3, 1)) if euler is None else np.asarray(euler, dtype=float)
    signals = {"position": np.zeros((3, 1, n)),
               "euler": np.broadcast_to(turned.reshape(3, -1), (3, n))[:, None]}
    for joint, row in rows.items():
        signals[f"joint.{joint}"] = np.broadcast_to(row, (n,))[None, None]
    return np.asarray(arm_frame_signal(NUMPY, signals, "position", point))[:, 0]


def reach_box(point: ir.ArmPoint, limits: Mapping[str, tuple[float, float]]
              ) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) [m], (3,) each: the outer box of the frame's offset from the root
    origin in world axes for a level root at any yaw (module docstring); ``limits``: joint
    name -> (lower, upper) [rad] of the joints of the chain."""
    radius, top, bottom = (_support(point, limits, u_h, u_z)
                           for u_h, u_z in ((1.0, 0.0), (0.0, 1.0), (0.0, -1.0)))
    return np.array([-radius, -radius, -bottom]), np.array([radius, radius, top])


def reach_polytope(point: ir.ArmPoint, limits: Mapping[str, tuple[float, float]]
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(normals (F, 3), bounds (F,) [m]): the outer polytope normals @ d <= bounds of the
    frame's offset d from the root origin (world axes, level root, any yaw; module
    docstring), over unit directions at `AZIMUTHS` x `ELEVATIONS` and the two poles."""
    normals, bounds = [np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])], []
    bounds = [_support(point, limits, 0.0, 1.0), _support(point, limits, 0.0, -1.0)]
    for elevation in ELEVATIONS:
        u_h, u_z = np.cos(elevation), np.sin(elevation)
        h = _support(point, limits, u_h, u_z)
        for azimuth in np.arange(AZIMUTHS) * 2 * np.pi / AZIMUTHS:
            normals.append(np.array([u_h * np.cos(azimuth), u_h * np.sin(azimuth), u_z]))
            bounds.append(h)
    return np.array(normals), np.array(bounds)


def _support(point: ir.ArmPoint, limits: Mapping[str, tuple[float, float]], u_h: float,
             u_z: float) -> float:
    """h(u) [m] of the module docstring for u_h = |horizontal part|, u_z, plus the margin."""
    bounds = tuple((float(limits[link.joint][0]), float(limits[link.joint][1]))
                   for link in point.chain)
    return _chain_support(point, bounds, float(u_h), float(u_z))


@lru_cache(maxsize=1024)  # a plan's MILP asks for the same supports each time (0.15 s)
def _chain_support(point: ir.ArmPoint, bounds: tuple[tuple[float, float], ...], u_h: float,
                   u_z: float) -> float:
    """`_support` with the chain's joint limits as ``bounds`` (lower, upper) [rad]."""
    names = [link.joint for link in point.chain]
    per_joint = max(2, int(round(GRID_POINTS ** (1.0 / max(len(names), 1)))))
    axes = [np.linspace(lo, hi, per_joint) for lo, hi in bounds]
    grid = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)

    def support(q: np.ndarray) -> np.ndarray:  # q (n, joints) -> (n,)
        o = arm_offsets(point, {name: q[:, i] for i, name in enumerate(names)})
        return u_h * np.hypot(o[0], o[1]) + u_z * o[2]

    sampled = support(grid)
    start = grid[int(np.argmax(sampled))]
    polished = minimize(lambda q: -float(support(q[None])[0]), start, method="L-BFGS-B",
                        bounds=bounds)
    return max(float(np.max(sampled)), -float(polished.fun)) + REACH_MARGIN


def chain_limits(vehicle) -> dict[str, tuple[float, float]]:
    """Joint name -> (lower, upper) [rad] of an articulated vehicle's joints."""
    return {joint.name: (joint.lower, joint.upper) for joint in vehicle.joints}
