"""Vehicle files (TOML): read once per file, whatever the vehicle's kind, and the checks of
a multirotor's table (the kinematic kinds' are in `kinematic`)."""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stlmission.compiler.language.errors import MissionFileError
from stlmission.compiler.language.limits import MAX_FILE_BYTES
from stlmission.compiler.language.source_files import check_regular_file
from stlmission.compiler.semantics.signals import PLANNED_KINDS
from stlmission.compiler.toml_schema import read_toml, reject_unknown_keys
from stlmission.compiler.vehicles.frames import RESERVED_FRAME_NAMES, BodyFrame, BodyFrames
from stlmission.compiler.vehicles.multirotor import (
    Matrix3,
    Rotor,
    Vector3,
    Vehicle,
    VehicleError,
    actuation_rank,
    allocation_matrix,
    hover_forces,
)

if TYPE_CHECKING:
    from stlmission.compiler.vehicles.articulated import ArticulatedVehicle
    from stlmission.compiler.vehicles.kinematic import KinematicVehicle

__all__ = [
    "check_flyable",
    "check_frame_name",
    "load_vehicle_file",
    "read_multirotor",
    "read_vehicle_bytes",
    "reject_rotor_keys",
    "rotor_constants",
    "rotor_spin",
    "rotor_table_list",
    "unit_axis",
    "read_urdf",
    "urdf_path",
    "vehicle_from_table",
]

# An axis whose norm differs from 1 by less than this is renormalised (it is rounding in
# the file); anything further off is rejected, because it is more likely a typo than an
# intended direction.
AXIS_NORM_TOLERANCE = 1e-6

# Relative tolerance for symmetry of a full 3x3 inertia matrix.
INERTIA_SYMMETRY_TOLERANCE = 1e-9

# A multirotor flies only if its rotors control the thrust and the three torques.
MIN_ACTUATION_RANK = 4

VEHICLE_KINDS = ("multirotor",)
TOP_LEVEL_KEYS = (
    "name",
    "kind",
    "mass",
    "inertia",
    "gravity",
    "force_min",
    "force_max",
    "c_f",
    "c_tau",
    "rotor",
    "frame",
)
ROTOR_KEYS = ("position", "axis", "spin")
# A URDF gives the rigid body and its frames; the TOML gives the rest.
URDF_TOP_LEVEL_KEYS = ("name", "kind", "urdf", "gravity", "force_min", "force_max", "c_f",
                       "c_tau", "rotor", "lock")
FROM_URDF = ("mass", "inertia", "frame")
FRAME_KEYS = ("name", "offset")



def load_vehicle_file(path: str | Path) -> Vehicle | KinematicVehicle | ArticulatedVehicle:
    """The vehicle a file describes: a `Vehicle` (multirotor), an `ArticulatedVehicle` (a
    URDF with moving joints and no ``[lock]``) or, for the kinds of
    `signals.PLANNED_KINDS`, a `KinematicVehicle`. Raises OSError when the file cannot be
    read and `VehicleError` (naming the file) for invalid TOML or content, including a
    multirotor that cannot hover within its force bounds.
    The file is read on every call and parsed once per content, so an edited file is
    never answered from the cache."""
    resolved = Path(path).resolve()
    content = read_vehicle_bytes(resolved, str(resolved), "a vehicle file")
    return _parse(str(resolved), content, _urdf_content(resolved, content))


def read_vehicle_bytes(path: Path, where: str, what: str) -> bytes:
    """The bytes of a file a vehicle names (the vehicle file, its URDF): a regular file of
    at most `MAX_FILE_BYTES`, as a mission file (`source_files.check_regular_file`), else
    VehicleError ``where: sentence`` (a device such as /dev/zero would never end). Raises
    OSError when it cannot be read (a missing file)."""
    if path.exists():  # a missing file is the caller's OSError
        try:
            check_regular_file(path, str(path), None, what)
        except MissionFileError as error:
            raise VehicleError(f"{where}: {error.message}") from None
    with open(path, "rb") as handle:
        raw = handle.read(MAX_FILE_BYTES + 1)
    if len(raw) > MAX_FILE_BYTES:  # it grew since the check
        raise VehicleError(f"{where}: '{path}' has more than {MAX_FILE_BYTES} bytes; a file "
                           f"may have at most {MAX_FILE_BYTES}")
    return raw


def _urdf_content(path: Path, content: bytes) -> bytes:
    """The bytes of the URDF a vehicle file names (b"" if none, unreadable or no regular
    file of at most 1 MB: the parse reports it), so that an edited URDF is never answered
    from the cache either."""
    try:
        urdf = tomllib.loads(content.decode()).get("urdf")
        return (read_vehicle_bytes(path.parent / urdf, str(path), "a URDF file")
                if isinstance(urdf, str) else b"")
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, OSError, ValueError, VehicleError):
        return b""


@lru_cache(maxsize=32)
def _parse(path: str, content: bytes, urdf_content: bytes
           ) -> Vehicle | KinematicVehicle | ArticulatedVehicle:
    """``urdf_content``: the URDF's bytes (`_urdf_content`), also part of the cache key."""
    try:
        table = tomllib.loads(content.decode())
    except UnicodeDecodeError:
        raise VehicleError(f"{path}: not a text (UTF-8) file") from None
    except tomllib.TOMLDecodeError as error:
        raise VehicleError(f"{path}: invalid TOML: {error}") from None
    if table.get("kind") in PLANNED_KINDS:
        # CasADi loads with the kinematic models only: a multirotor mission's `check` skips it
        from stlmission.compiler.vehicles.kinematic import kinematic_from_table

        return kinematic_from_table(table, path)
    if "urdf" in table and "lock" not in table and _urdf_moves(table, path, urdf_content):
        from stlmission.compiler.vehicles.articulated import articulated_from_table

        return articulated_from_table(table, path)
    return vehicle_from_table(table, path)


def _urdf_moves(table: Mapping[str, Any], source: str, content: bytes) -> bool:
    """Whether the vehicle's URDF loads with moving joints (an articulated vehicle); a URDF
    that does not load is the rigid reader's to report."""
    from stlmission.compiler.vehicles.urdf import load_model

    gravity = table.get("gravity")
    if not content or isinstance(gravity, bool) or not isinstance(gravity, int | float):
        return False
    try:
        return load_model(content, float(gravity), source, rigid=False).njoints > 2
    except VehicleError:
        return False


def read_multirotor(path: str | Path) -> Vehicle:
    """The multirotor of a vehicle file (`multirotor.load_vehicle`); every problem is a
    `VehicleError` naming the file and the key."""
    return vehicle_from_table(read_toml(path, VehicleError, "vehicle file"), str(path))


def vehicle_from_table(table: Mapping[str, Any], source: str) -> Vehicle:
    """A multirotor from a vehicle file's table (``source`` names it in errors)."""
    with np.errstate(all="ignore"):  # absurd magnitudes overflow: the checks say so
        return _multirotor(table, source)


def reject_urdf_given_keys(table: Mapping[str, Any], source: str) -> None:
    """A `VehicleError` for a key of a URDF vehicle's file that its URDF gives (`FROM_URDF`:
    mass, inertia, frames)."""
    given = [key for key in FROM_URDF if key in table]
    if given:
        raise VehicleError(f"{source}: {given[0]}: the URDF gives the mass, inertia and "
                           f"frames; remove {given[0]} from the vehicle file")


def _multirotor(table: Mapping[str, Any], source: str) -> Vehicle:
    if table.get("kind") in PLANNED_KINDS:  # vehicles.kinematic builds those
        raise VehicleError(f"{source}: kind: a {table['kind']} has no rotors; this needs a "
                           "multirotor (only planning and robustness take kinematic vehicles)")
    if "urdf" in table:
        reject_urdf_given_keys(table, source)
    reject_unknown_keys(table, URDF_TOP_LEVEL_KEYS if "urdf" in table else TOP_LEVEL_KEYS,
                        f"{source}:", VehicleError, separator=" ")

    name = _require(table, "name", source)
    if not isinstance(name, str) or not name:
        raise VehicleError(f"{source}: name: expected a non-empty string, got {name!r}")
    kind = _require(table, "kind", source)
    if kind not in VEHICLE_KINDS:
        raise VehicleError(f"{source}: kind: expected one of {list(VEHICLE_KINDS)}, got {kind!r}")

    gravity, force_min, force_max, c_f, c_tau = rotor_constants(table, source)
    rotor_tables = rotor_table_list(table, source)
    if "urdf" in table:
        mass, inertia, rotors, frames = _urdf_body(table, rotor_tables, source)
    else:
        mass = _positive(table, "mass", source)
        inertia = _inertia(_require(table, "inertia", source), source)
        rotors = tuple(_rotor(entry, index, source) for index, entry in enumerate(rotor_tables))
        frames = _frames(table.get("frame", []), source)

    vehicle = Vehicle(
        name=name,
        kind=kind,
        mass=mass,
        inertia=inertia,
        gravity=gravity,
        force_min=force_min,
        force_max=force_max,
        c_f=c_f,
        c_tau=c_tau,
        rotors=rotors,
        source=source,
        frames=frames,
        urdf=urdf_path(table, source) if "urdf" in table else "",
    )
    check_flyable(vehicle, source)
    return vehicle


def rotor_constants(table: Mapping[str, Any], source: str
                    ) -> tuple[float, float, float, float, float]:
    """gravity [m/s^2], force_min, force_max [N], c_f [N/Hz^2], c_tau [N m/Hz^2] of a
    multirotor's file, checked (positive, 0 <= force_min < force_max)."""
    gravity = _positive(table, "gravity", source)
    force_min = _number(_require(table, "force_min", source), "force_min", source)
    force_max = _number(_require(table, "force_max", source), "force_max", source)
    if force_min < 0.0:
        raise VehicleError(f"{source}: force_min: must be >= 0 N, got {force_min}")
    if force_min >= force_max:
        raise VehicleError(
            f"{source}: force_min, force_max: force_min ({force_min} N) must be below "
            f"force_max ({force_max} N)"
        )
    c_f = _positive(table, "c_f", source)
    c_tau = _positive(table, "c_tau", source)
    return gravity, force_min, force_max, c_f, c_tau


def rotor_table_list(table: Mapping[str, Any], source: str) -> list[Any]:
    """The ``[[rotor]]`` tables of a multirotor's file: at least one."""
    rotor_tables = _require(table, "rotor", source)
    if not isinstance(rotor_tables, list) or not rotor_tables:
        raise VehicleError(f"{source}: rotor: expected at least one [[rotor]] table")
    return rotor_tables


def urdf_path(table: Mapping[str, Any], source: str) -> str:
    """The URDF a vehicle file names, resolved against the file's folder."""
    urdf = table["urdf"]
    if not isinstance(urdf, str) or not urdf:
        raise VehicleError(f"{source}: urdf: expected a file name relative to the vehicle "
                           f"file, got {urdf!r}")
    return str((Path(source).parent / urdf).resolve())


def read_urdf(table: Mapping[str, Any], source: str) -> tuple[Path, bytes]:
    """The URDF a vehicle file names (resolved) and its bytes; VehicleError naming the
    vehicle file when it cannot be read or is no regular file of at most 1 MB."""
    path = Path(urdf_path(table, source))
    try:
        return path, read_vehicle_bytes(path, f"{source}: urdf", "a URDF file")
    except OSError as error:
        raise VehicleError(f"{source}: urdf: cannot read {path} "
                           f"({error.strerror or error})") from None


def _urdf_body(table: Mapping[str, Any], rotor_tables: list[Any], source: str
               ) -> tuple[float, Matrix3, tuple[Rotor, ...], BodyFrames]:
    """Mass, inertia about the CoM, rotors and frames from the URDF (`urdf`)."""
    from stlmission.compiler.vehicles.urdf import read_rigid_body  # Pinocchio: URDFs only

    path, content = read_urdf(table, source)
    body = read_rigid_body(table, rotor_tables, source, path, content)
    inertia = _inertia([list(row) for row in body.inertia], source,
                       f"urdf: {path}: the links' inertia about the CoM")
    return body.mass, inertia, body.rotors, body.frames


def check_flyable(vehicle: Vehicle, source: str) -> None:
    """What the planner and the flight would otherwise find late: the weight is a finite
    force, the rotors control thrust and three torques (allocation rank >= 4), and some
    rotor forces within the bounds hold level hover (`multirotor.hover_forces`)."""
    weight = vehicle.mass * vehicle.gravity
    if not np.isfinite(weight):
        raise VehicleError(f"{source}: mass, gravity: the weight m g is not a finite force "
                           f"(mass {vehicle.mass} kg, gravity {vehicle.gravity} m/s^2)")
    lift = vehicle.n_rotors * vehicle.force_max
    if weight > lift:
        raise VehicleError(
            f"{source}: force_max: {vehicle.n_rotors} rotors of at most {vehicle.force_max} N "
            f"cannot lift the weight m g = {weight:.4g} N")
    if not np.all(np.isfinite(allocation_matrix(vehicle))):
        raise VehicleError(f"{source}: rotor: the rotor positions and c_tau / c_f are too "
                           "large: the allocation matrix is not finite")
    rank = actuation_rank(vehicle)
    if rank < MIN_ACTUATION_RANK:
        raise VehicleError(
            f"{source}: rotor: the {vehicle.n_rotors} rotor(s) control {rank} of the 6 "
            f"wrench directions (allocation rank {rank}); a multirotor needs at least "
            f"{MIN_ACTUATION_RANK}: the thrust and three torques")
    hover_forces(vehicle)


def _rotor(entry: Any, index: int, source: str) -> Rotor:
    key = f"rotor[{index}]"
    if not isinstance(entry, Mapping):
        raise VehicleError(f"{source}: {key}: expected a table")
    reject_rotor_keys(entry, ROTOR_KEYS, key, source)
    position = _vector3(_require(entry, "position", source, key), f"{key}.position", source)
    axis = unit_axis(_require(entry, "axis", source, key), f"{key}.axis", source)
    return Rotor(
        position=position,
        axis=(float(axis[0]), float(axis[1]), float(axis[2])),
        spin=rotor_spin(entry, key, source),
    )


def reject_rotor_keys(entry: Mapping[str, Any], keys: tuple[str, ...], key: str,
                      source: str) -> None:
    """A `VehicleError` for a key of rotor table ``key`` that is not in ``keys``."""
    reject_unknown_keys(entry, keys, f"{source}: {key}", VehicleError)


def unit_axis(value: Any, key: str, source: str) -> np.ndarray:
    """A rotor axis: 3 numbers of norm 1 (to `AXIS_NORM_TOLERANCE`), renormalised."""
    axis = np.array(_vector3(value, key, source))
    norm = float(np.linalg.norm(axis))
    if abs(norm - 1.0) > AXIS_NORM_TOLERANCE:
        raise VehicleError(f"{source}: {key}: must be a unit vector, got norm {norm:.6g}")
    return axis / norm


def rotor_spin(entry: Mapping[str, Any], key: str, source: str) -> int:
    """A rotor's ``spin``: +1 or -1."""
    spin = _require(entry, "spin", source, key)
    if isinstance(spin, bool) or spin not in (1, -1):
        raise VehicleError(f"{source}: {key}.spin: expected +1 or -1, got {spin!r}")
    return int(spin)


def _frames(value: Any, source: str) -> BodyFrames:
    """The ``[[frame]]`` tables: a name and an offset from the CoM in body axes [m]."""
    if not isinstance(value, list):
        raise VehicleError(f"{source}: frame: expected [[frame]] tables")
    frames: list[BodyFrame] = []
    for index, entry in enumerate(value):
        key = f"frame[{index}]"
        if not isinstance(entry, Mapping):
            raise VehicleError(f"{source}: {key}: expected a table")
        reject_unknown_keys(entry, FRAME_KEYS, f"{source}: {key}", VehicleError)
        name = _require(entry, "name", source, key)
        check_frame_name(name, source, [frame.name for frame in frames])
        offset = _vector3(_require(entry, "offset", source, key), f"{key}.offset", source)
        frames.append(BodyFrame(name, offset))
    return BodyFrames(frames)


RESERVED_PART_NAMES = frozenset({"body", "base", "joint", "rotor"})


def check_frame_name(name: Any, source: str, taken: list[str]) -> None:
    """A body frame's name is an ASCII identifier, no vehicle signal's name (it prefixes
    signals such as ``tool.position``) and not in ``taken``; else a `VehicleError`
    naming the file and the frame."""
    if not isinstance(name, str) or not (name.isascii() and name.isidentifier()):
        raise VehicleError(f"{source}: frame {name!r}: a frame name must be an identifier "
                           "(letters, digits, underscores)")
    if name in RESERVED_FRAME_NAMES:
        what = ("a reserved word of the mission language (body, base, joint and rotor name "
                "the vehicle's own parts)" if name in RESERVED_PART_NAMES
                else "a vehicle signal's")
        raise VehicleError(f"{source}: frame {name!r}: the name is {what}; rename the frame")
    if name in taken:
        raise VehicleError(f"{source}: frame {name!r}: declared twice")


def _inertia(value: Any, source: str, key: str = "inertia") -> Matrix3:
    """Accepts [Jxx, Jyy, Jzz] (diagonal) or a 3x3 nested list; checks physical validity."""
    if isinstance(value, list) and len(value) == 3 and all(isinstance(row, list) for row in value):
        rows = [_vector3(row, f"{key}[{i}]", source) for i, row in enumerate(value)]
        J = np.array(rows)
    elif isinstance(value, list) and len(value) == 3:
        J = np.diag(_vector3(value, key, source))
    else:
        raise VehicleError(
            f"{source}: {key}: expected [Jxx, Jyy, Jzz] or a 3x3 matrix in kg m^2, got {value!r}"
        )
    scale = float(np.max(np.abs(J)))
    if not np.allclose(J, J.T, rtol=0.0, atol=INERTIA_SYMMETRY_TOLERANCE * scale):
        raise VehicleError(f"{source}: {key}: the inertia matrix must be symmetric")
    J = 0.5 * (J + J.T)
    if not np.isfinite(scale) or not np.all(np.isfinite(J)):
        raise VehicleError(f"{source}: {key}: the moments are too large")
    eigenvalues = np.linalg.eigvalsh(J)
    if not eigenvalues[0] > 0.0:
        raise VehicleError(
            f"{source}: {key}: must be positive definite, eigenvalues "
            f"{[float(f'{e:.6g}') for e in eigenvalues]} kg m^2"
        )
    # A rigid body's principal moments obey the triangle inequality (each is at most the
    # sum of the other two); a violation means a typo, not a real vehicle.
    if eigenvalues[2] > eigenvalues[0] + eigenvalues[1] * (1.0 + 1e-12):
        raise VehicleError(
            f"{source}: {key}: principal moments {[float(f'{e:.6g}') for e in eigenvalues]} "
            "kg m^2 violate the triangle inequality (no rigid body has them)"
        )
    return tuple(tuple(float(x) for x in row) for row in J)  # type: ignore[return-value]


def _require(table: Mapping[str, Any], key: str, source: str, parent: str = "") -> Any:
    if key not in table:
        where = f"{parent}.{key}" if parent else key
        raise VehicleError(f"{source}: {where}: missing key")
    return table[key]


def _number(value: Any, key: str, source: str) -> float:
    # bool is an int subclass in Python; `mass = true` is a mistake, not 1 kg.
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise VehicleError(f"{source}: {key}: expected a number, got {value!r}")
    number = float(value)
    if not np.isfinite(number):
        raise VehicleError(f"{source}: {key}: expected a finite number, got {value!r}")
    return number


def _positive(table: Mapping[str, Any], key: str, source: str) -> float:
    number = _number(_require(table, key, source), key, source)
    if number <= 0.0:
        raise VehicleError(f"{source}: {key}: must be positive, got {number}")
    return number


def _vector3(value: Any, key: str, source: str) -> Vector3:
    if not isinstance(value, list) or len(value) != 3:
        got = f"{len(value)} items" if isinstance(value, list) else repr(value)
        raise VehicleError(f"{source}: {key}: expected 3 numbers, got {got}")
    x, y, z = (_number(item, key, source) for item in value)
    return (x, y, z)
