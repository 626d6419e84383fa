"""Where each quantity sits in a multirotor's state and input vectors: the rigid vehicle's
``12 + N_p`` states and the articulated vehicle's ``12 + 2 n_j + N_p``, one layout::

    x = (p, eta, v, omega, q, q_dot, xi)      u = (xi_dot, q_ddot)
    p      root position [m], world (a rigid vehicle's root is its CoM)
    eta    roll, pitch, yaw [rad]             v      velocity [m/s], world
    omega  angular velocity [rad/s], body     q      joint angles [rad] (none when rigid)
    q_dot  joint rates [rad/s]                xi     rotor forces [N]
    xi_dot rotor force rates [N/s]            q_ddot joint accelerations [rad/s^2]

An arm's joints are commanded by acceleration (servos); the torques that give those
accelerations are derived (`articulated.joint_torque_function`).

Joints are in the vehicle's order (Pinocchio's: parents first).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["RIGID_BODY_STATES", "StateLayout"]

RIGID_BODY_STATES = 12  # p, eta, v, omega


@dataclass(frozen=True, slots=True)
class StateLayout:
    """The slices of a multirotor's state and input vectors by name (module docstring).

    Attributes:
        n_rotors: N_p.
        joints: The joints' names in state order (empty for a rigid vehicle).
    """

    n_rotors: int
    joints: tuple[str, ...] = ()

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def position(self) -> slice:
        return slice(0, 3)

    @property
    def euler(self) -> slice:
        return slice(3, 6)

    @property
    def velocity(self) -> slice:
        return slice(6, 9)

    @property
    def omega(self) -> slice:
        return slice(9, 12)

    @property
    def joint_angles(self) -> slice:
        return slice(RIGID_BODY_STATES, RIGID_BODY_STATES + self.n_joints)

    @property
    def joint_rates(self) -> slice:
        start = RIGID_BODY_STATES + self.n_joints
        return slice(start, start + self.n_joints)

    @property
    def rotor_forces(self) -> slice:
        start = RIGID_BODY_STATES + 2 * self.n_joints
        return slice(start, start + self.n_rotors)

    @property
    def state_size(self) -> int:
        """nx = 12 + 2 n_j + N_p."""
        return RIGID_BODY_STATES + 2 * self.n_joints + self.n_rotors

    @property
    def rotor_force_rates(self) -> slice:
        """Of the input vector."""
        return slice(0, self.n_rotors)

    @property
    def joint_accelerations(self) -> slice:
        """Of the input vector."""
        return slice(self.n_rotors, self.n_rotors + self.n_joints)

    @property
    def input_size(self) -> int:
        """nu = N_p + n_j."""
        return self.n_rotors + self.n_joints

    def joint_index(self, name: str) -> int:
        """The position of joint ``name`` in q (KeyError for a joint the vehicle lacks)."""
        try:
            return self.joints.index(name)
        except ValueError:
            raise KeyError(name) from None
