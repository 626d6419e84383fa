<?xml version="1.0"?>
<!--
  The paper's tilted hexarotor with a two-joint arm in place of the rigid stick (issue #18,
  part 3: articulated vehicles). Body and rotors exactly as tilted_hexarotor_tool.urdf.

  The arm hangs below the body, in the body's x-z plane, straight forward at zero angles
  (its tip then where the stick's is: 0.8 m ahead of the body's centre, 0.12 m below the
  rotor plane). Dimensions chosen here (the paper's vehicle has a rigid stick, no arm):
    shoulder  revolute about body y at (0.15, 0, -0.12) m; angle in [-0.2, 1.4] rad
              (positive pitches the arm down; 0.2 rad up keeps it under rotor 0's disc)
    upper_arm 0.35 m carbon tube with the shoulder servo, 0.15 kg, centre 0.175 m out
    elbow     revolute about y at the upper arm's end; angle in [-1.5, 1.5] rad
    forearm   0.3 m tube with the elbow servo, 0.1 kg, centre 0.15 m out
    tool      massless frame at the forearm's end, where the object is held
  Servo limits: 3 rad/s and 4 N m (shoulder), 4 rad/s and 2 N m (elbow), typical of
  hobby-grade high-torque servos. Rods as thin tubes of radius 8 mm:
  ixx = m r^2, iyy = izz = m (L^2 / 12 + r^2 / 2).
-->
<robot name="tilted_hexarotor_arm">
  <link name="body">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.25"/>
      <inertia ixx="2.07e-2" ixy="0" ixz="0" iyy="2.10e-2" iyz="0" izz="3.10e-2"/>
    </inertial>
  </link>

  <link name="upper_arm">
    <inertial>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="9.6e-6" ixy="0" ixz="0" iyy="1.53605e-3" iyz="0" izz="1.53605e-3"/>
    </inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="body"/>
    <child link="upper_arm"/>
    <origin xyz="0.15 0 -0.12" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.2" upper="1.4" effort="4" velocity="3"/>
  </joint>

  <link name="forearm">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="6.4e-6" ixy="0" ixz="0" iyy="7.532e-4" iyz="0" izz="7.532e-4"/>
    </inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="2" velocity="4"/>
  </joint>

  <link name="tool"/>
  <joint name="tool_mount" type="fixed">
    <parent link="forearm"/>
    <child link="tool"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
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
