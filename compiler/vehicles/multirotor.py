"""Multirotor vehicle model: the vehicle file (TOML), its rotors and the allocation matrix.

A vehicle file gives the rigid body (mass, inertia about the centre of mass, gravity) and
an explicit list of rotors. All quantities are SI and expressed in the body frame, whose
origin is the centre of mass (CoM), x forward, y left, z up.

Rotor model (paper, Section "System modeling"): rotor ``i`` with squared speed
``Omega_i`` [Hz^2] produces the force ``xi_i = c_f Omega_i`` [N] along its unit axis
``z_i`` and the drag torque ``c_tau Omega_i`` [N m] about it. With ``xi_i`` as the rotor
variable the body wrench about the CoM is::

    force_i  = xi_i z_i
    torque_i = (p_i x z_i + spin_i (c_tau / c_f) z_i) xi_i

Spin convention: ``spin_i = +1`` means the propeller turns clockwise seen from the tip of
``z_i`` (its angular velocity points along ``-z_i``); the motor's reaction to the
aerodynamic drag then pushes the body along ``+z_i``. ``spin_i = -1`` is counter-clockwise
and gives ``-z_i``. The paper folds this sign into a per-rotor ``c_tau_i``; here ``c_tau``
is a positive magnitude and the sign lives in ``spin``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stlmission.compiler.vehicles.frames import BodyFrame, BodyFrames
from stlmission.compiler.vehicles.state_layout import StateLayout

__all__ = [
    "BodyFrame",
    "BodyFrames",
    "Rotor",
    "Vehicle",
    "VehicleError",
    "actuation_rank",
    "allocation_matrix",
    "hover_forces",
    "load_vehicle",
    "rotor_speed_hz",
]

# Relative tolerance on the wrench balance of a hover solution.
HOVER_WRENCH_TOLERANCE = 1e-9

Vector3 = tuple[float, float, float]
Matrix3 = tuple[Vector3, Vector3, Vector3]


class VehicleError(ValueError):
    """A vehicle file is malformed or describes an impossible vehicle.

    The message starts with the file path and the offending key, e.g.
    ``specs/vehicles/x.toml: rotor[2].axis: expected 3 numbers, got 2``.
    """


@dataclass(frozen=True, slots=True)
class Rotor:
    """One motor-propeller unit, in the body frame.

    Attributes:
        position: Rotor centre p_i [m] in the body frame (relative to the CoM).
        axis: Unit thrust direction z_i [-] in the body frame.
        spin: +1 (clockwise seen from the tip of ``axis``: drag torque on the body along
            +axis) or -1 (counter-clockwise: along -axis).
    """

    position: Vector3
    axis: Vector3
    spin: int


@dataclass(frozen=True, slots=True)
class Vehicle:
    """A multirotor as read from its vehicle file.

    Attributes:
        name: Vehicle name.
        kind: Vehicle kind; only ``"multirotor"`` exists.
        mass: m [kg].
        inertia: J [kg m^2], 3x3 symmetric positive definite, about the CoM in body axes.
        gravity: g [m/s^2], magnitude; the world gravity vector is (0, 0, -g).
        force_min: Lower rotor force bound [N].
        force_max: Upper rotor force bound [N].
        c_f: Force coefficient [N/Hz^2]: xi = c_f Omega, Omega the squared speed [Hz^2].
        c_tau: Drag-torque coefficient [N m/Hz^2]: torque = c_tau Omega (magnitude).
        rotors: The rotors, in file order; rotor i drives column i of the allocation matrix.
        source: File the vehicle came from ("" if built in code); not part of equality.
        frames: Body frames by name (`frames.BodyFrame`: offset from the CoM in body
            axes), e.g. ``tool``; empty unless the file declares some. A mapping given
            here is stored as an immutable `BodyFrames`.
        urdf: The URDF file the rigid body came from ("" for a TOML-only vehicle); not
            part of equality (the numbers are).
    """

    name: str
    kind: str
    mass: float
    inertia: Matrix3
    gravity: float
    force_min: float
    force_max: float
    c_f: float
    c_tau: float
    rotors: tuple[Rotor, ...]
    source: str = field(default="", compare=False)
    frames: Mapping[str, BodyFrame] = BodyFrames()
    urdf: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.frames, BodyFrames):
            # frozen: the conversion to the hashable mapping happens once, here
            object.__setattr__(self, "frames", BodyFrames(self.frames.values()))

    @property
    def n_rotors(self) -> int:
        """N_p, the number of rotors."""
        return len(self.rotors)

    @property
    def joints(self) -> tuple[()]:
        """None: a rigid vehicle (`articulated.ArticulatedVehicle` has an arm's)."""
        return ()

    @property
    def layout(self) -> StateLayout:
        """Where each quantity sits in the state (12 + N_p) and input (N_p) vectors."""
        return StateLayout(self.n_rotors)

    @property
    def inertia_matrix(self) -> np.ndarray:
        """J [kg m^2] as a 3x3 array."""
        return np.array(self.inertia, dtype=float)

    @property
    def drag_ratio(self) -> float:
        """c_tau / c_f [m]: drag torque per unit rotor force."""
        return self.c_tau / self.c_f

    @property
    def gravity_vector(self) -> np.ndarray:
        """World gravity acceleration (0, 0, -g) [m/s^2]."""
        return np.array([0.0, 0.0, -self.gravity])


def load_vehicle(path: str | Path) -> Vehicle:
    """Reads and validates a vehicle file.

    Args:
        path: TOML vehicle file (see ``specs/vehicles/tilted_hexarotor.toml``).

    Returns:
        The validated vehicle; rotor axes are normalised to unit length.

    Raises:
        VehicleError: The file cannot be read or parsed, a key is missing, unknown or of
            the wrong shape, or the values are physically impossible (non-positive mass,
            inertia not symmetric positive definite or violating the triangle inequality,
            force_min >= force_max, non-unit axis, spin not +-1, ...).
    """
    from stlmission.compiler.vehicles.files import read_multirotor  # files builds on this

    return read_multirotor(path)


def allocation_matrix(vehicle: Vehicle) -> np.ndarray:
    """The allocation matrix G mapping rotor forces to the body wrench about the CoM.

    ``[f; tau] = G xi`` with f [N] and tau [N m] in the body frame and xi [N] the rotor
    forces; column i is ``[z_i; p_i x z_i + spin_i (c_tau / c_f) z_i]``.

    Returns:
        G, shape (6, N_p); rows 0-2 are G_f (force), rows 3-5 G_tau (torque).
    """
    columns = []
    for rotor in vehicle.rotors:
        axis = np.array(rotor.axis)
        position = np.array(rotor.position)
        torque = np.cross(position, axis) + rotor.spin * vehicle.drag_ratio * axis
        columns.append(np.concatenate([axis, torque]))
    return np.column_stack(columns)


def actuation_rank(vehicle: Vehicle) -> int:
    """Rank of the allocation matrix: 6 is fully actuated, 4 is a flat multirotor."""
    return int(np.linalg.matrix_rank(allocation_matrix(vehicle)))


def hover_forces(vehicle: Vehicle) -> np.ndarray:
    """Rotor forces xi [N] that hold the vehicle in level hover.

    Solves ``G xi = (0, 0, m g, 0, 0, 0)`` (body frame, level attitude) for the
    minimum-norm xi within ``[force_min, force_max]``. The unconstrained minimum-norm
    solution (pseudo-inverse) is used when it is within bounds; otherwise the bounded
    problem is solved over the null space of G.

    Returns:
        xi, shape (N_p,).

    Raises:
        VehicleError: No rotor forces within the bounds balance the weight.
    """
    G = allocation_matrix(vehicle)
    weight = np.array([0.0, 0.0, vehicle.mass * vehicle.gravity, 0.0, 0.0, 0.0])
    tolerance = HOVER_WRENCH_TOLERANCE * max(1.0, vehicle.mass * vehicle.gravity)  # |weight|

    with np.errstate(all="ignore"):  # absurd magnitudes overflow: reported below
        forces = np.linalg.pinv(G) @ weight
        residual = float(np.linalg.norm(G @ forces - weight))
    if not np.all(np.isfinite(forces)) or not residual <= tolerance:
        raise VehicleError(
            f"{vehicle.source or vehicle.name}: rotor: the rotors cannot produce the "
            f"hover wrench {weight.tolist()} (allocation rank {actuation_rank(vehicle)})"
        )
    if np.all(forces >= vehicle.force_min) and np.all(forces <= vehicle.force_max):
        return forces

    # Every solution is forces + N z with N a basis of the null space of G. Search z for
    # the minimum-norm point inside the box; the equality then holds by construction (and
    # SLSQP is spared G's dependent rows, e.g. the zero lateral-force rows of a flat hex).
    # imported here: scipy.optimize takes 0.4 s, and reading a mission needs none of it
    from scipy.linalg import null_space
    from scipy.optimize import minimize

    null_basis = null_space(G)
    if null_basis.shape[1] > 0:
        lower, upper = vehicle.force_min, vehicle.force_max
        result = minimize(
            lambda z: 0.5 * float((forces + null_basis @ z) @ (forces + null_basis @ z)),
            np.zeros(null_basis.shape[1]),
            jac=lambda z: null_basis.T @ (forces + null_basis @ z),
            method="SLSQP",
            constraints=[
                {
                    "type": "ineq",
                    "fun": lambda z: np.concatenate(
                        [forces + null_basis @ z - lower, upper - forces - null_basis @ z]
                    ),
                    "jac": lambda _: np.vstack([null_basis, -null_basis]),
                }
            ],
            options={"ftol": 1e-14, "maxiter": 500},
        )
        candidate = forces + null_basis @ result.x
        # SLSQP may end a hair outside the box; accept rounding, not a real violation.
        slack = 1e-9 * max(1.0, upper)
        if (
            result.success
            and np.all(candidate >= lower - slack)
            and np.all(candidate <= upper + slack)
        ):
            return np.clip(candidate, lower, upper)
    raise VehicleError(
        f"{vehicle.source or vehicle.name}: force_min, force_max: no rotor forces in "
        f"[{vehicle.force_min}, {vehicle.force_max}] N hold level hover "
        f"(weight {vehicle.mass * vehicle.gravity:.4g} N)"
    )


def rotor_speed_hz(vehicle: Vehicle, xi: Any) -> Any:
    """Rotor speed [Hz] producing force xi [N]: sqrt(xi / c_f).

    Args:
        vehicle: The vehicle (for c_f).
        xi: Rotor forces [N]: a float, a NumPy array or a CasADi expression (the planner
            uses the latter for speed limits).

    Returns:
        The speeds [Hz], of the same kind as ``xi``.

    Raises:
        ValueError: A numeric force is negative.
    """
    if _is_casadi(xi):
        import casadi

        return casadi.sqrt(xi / vehicle.c_f)
    forces = np.asarray(xi, dtype=float)
    if np.any(forces < 0.0):
        raise ValueError(f"rotor forces must be non-negative, got {forces.tolist()}")
    speeds = np.sqrt(forces / vehicle.c_f)
    return float(speeds) if speeds.ndim == 0 else speeds


def _is_casadi(value: Any) -> bool:
    return type(value).__module__.startswith("casadi")
