<?xml version="1.0"?>
<!--
  The paper's fully actuated tilted hexarotor carrying the handover tool on a rigid stick
  (paper, Section "Scenario description": "an MRAV equipped with a rigidly attached stick
  carrying a tool"; the rigid attachment "eliminates pendulum effects").

  Read by Pinocchio on a free-flyer (compiler/vehicles/urdf.py): every joint is fixed, so
  the links merge into one rigid body; the vehicle's body frame is at the total centre of
  mass with the axes of the root link `body` (x forward, y left, z up).

  body      the hexarotor frame: mass and inertia of the paper's Table "tableParamters"
            (m = 2.25 kg, J = diag(2.07e-2, 2.10e-2, 3.10e-2) kg m^2), origin at its CoM;
            the same numbers as tilted_hexarotor.toml.
  rotor_i   massless frames: origin at the rotor centre, z axis along the thrust.
            Geometry as tilted_hexarotor.toml [G]: arm angle theta_i = 60 deg * i, arm
            length 0.39 m, tilt alpha_i = +20 deg (even i) / -20 deg (odd i) about the arm,
            i.e. rpy = (alpha_i, 0, theta_i) (URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)).
  tool      the tip of the stick, where the object is held. The paper states no
            dimensions (its figure shows a stick reaching forward, well past the
            propellers, toward the operator), so they are chosen here:
              length 0.8 m along body +x from the body's centre: the tip is 0.41 m ahead
                of rotor 0's hub, about 0.3 m beyond a 10-inch propeller's disc, so the
                operator's hand never comes near a propeller;
              0.1 m below the rotor plane, so the stick passes under rotor 0's tilted disc
                (which reaches 0.127 sin 20 deg = 0.043 m below the hub);
              mass 0.1 kg: a 16 mm carbon-fibre tube (about 75 g/m) plus the tool clip,
                modelled as a thin tube of radius 8 mm whose centre is 0.4 m behind the tip:
                ixx = m r^2, iyy = izz = m (L^2 / 12 + r^2 / 2).
            The object handed over is not part of the vehicle.
-->
<robot name="tilted_hexarotor_tool">
  <link name="body">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.25"/>
      <inertia ixx="2.07e-2" ixy="0" ixz="0" iyy="2.10e-2" iyz="0" izz="3.10e-2"/>
    </inertial>
  </link>

  <link name="tool">
    <inertial>
      <origin xyz="-0.4 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="6.4e-6" ixy="0" ixz="0" iyy="5.3365e-3" iyz="0" izz="5.3365e-3"/>
    </inertial>
  </link>
  <joint name="stick" type="fixed">
    <parent link="body"/>
    <child link="tool"/>
    <origin xyz="0.8 0 -0.1" rpy="0 0 0"/>
  </joint>

  <link name="rotor_0"/>
  <joint name="rotor_0_mount" type="fixed">  <!-- theta = 0 deg, alpha = +20 deg -->
    <parent link="body"/>
    <child link="rotor_0"/>
    <origin xyz="0.39 0 0" rpy="0.3490658503988659 0 0"/>
  </joint>
  <link name="rotor_1"/>
  <joint name="rotor_1_mount" type="fixed">  <!-- theta = 60 deg, alpha = -20 deg -->
    <parent link="body"/>
    <child link="rotor_1"/>
    <origin xyz="0.195 0.337749907476 0" rpy="-0.3490658503988659 0 1.0471975511965976"/>
  </joint>
  <link name="rotor_2"/>
  <joint name="rotor_2_mount" type="fixed">  <!-- theta = 120 deg, alpha = +20 deg -->
    <parent link="body"/>
    <child link="rotor_2"/>
    <origin xyz="-0.195 0.337749907476 0" rpy="0.3490658503988659 0 2.0943951023931953"/>
  </joint>
  <link name="rotor_3"/>
  <joint name="rotor_3_mount" type="fixed">  <!-- theta = 180 deg, alpha = -20 deg -->
    <parent link="body"/>
    <child link="rotor_3"/>
    <origin xyz="-0.39 0 0" rpy="-0.3490658503988659 0 3.141592653589793"/>
  </joint>
  <link name="rotor_4"/>
  <joint name="rotor_4_mount" type="fixed">  <!-- theta = 240 deg, alpha = +20 deg -->
    <parent link="body"/>
    <child link="rotor_4"/>
    <origin xyz="-0.195 -0.337749907476 0" rpy="0.3490658503988659 0 4.1887902047863905"/>
  </joint>
  <link name="rotor_5"/>
  <joint name="rotor_5_mount" type="fixed">  <!-- theta = 300 deg, alpha = -20 deg -->
    <parent link="body"/>
    <child link="rotor_5"/>
    <origin xyz="0.195 -0.337749907476 0" rpy="-0.3490658503988659 0 5.235987755982989"/>
  </joint>
</robot>
