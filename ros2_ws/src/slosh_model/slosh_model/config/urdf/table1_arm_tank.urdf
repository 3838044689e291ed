<?xml version="1.0"?>
<!-- The paper's planar arm and tank (Table I), for `slosh-model from-urdf`:
       slosh-model from-urdf table1_arm_tank.urdf \
           --joints arm_joint_1 arm_joint_2 tank_joint
     gives Table I's m1 m2 l1 l2 I1 I2 lc1 lc2 m_t I_t and l_t + l_ct. The tilting plane is
     x-z (z up, URDF's gravity along -z); the joint axes are -y, so that a positive angle
     raises a link (counter-clockwise in docs/CONVENTIONS.md's x-y view). At zero the links lie
     along x and the tank hangs upright. The liquid is not a body: the description adds it.
     Effort limits are the motor torques tau = (u1 + u3, u2 + u3, u3) at the paper's u_p. -->
<robot name="slosh_table1">
  <link name="base_link"/>

  <joint name="arm_joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="585.75" velocity="3.0"/>
  </joint>
  <link name="link_1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="2.0" iyz="0" izz="2.0"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 0.05 0.05"/></geometry>
    </visual>
  </link>

  <joint name="arm_joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="204.65" velocity="3.0"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="2.0" iyz="0" izz="2.0"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 0.05 0.05"/></geometry>
    </visual>
  </link>

  <joint name="tank_joint" type="revolute">
    <parent link="link_2"/>
    <child link="tank"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.5708" upper="1.5708" effort="12.96" velocity="3.0"/>
  </joint>
  <!-- The tank: CR at the joint, 0.033 m above the free surface at h_s = 0.14 m, so the
       0.17 m high box's bottom is 0.173 m below the joint; the CM is l_t + l_ct = 0.146 m
       below the joint. -->
  <link name="tank">
    <inertial>
      <origin xyz="0 0 -0.146" rpy="0 0 0"/>
      <mass value="1.68"/>
      <inertia ixx="7.193e-3" ixy="0" ixz="0" iyy="7.193e-3" iyz="0" izz="5.0e-3"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.088" rpy="0 0 0"/>
      <geometry><box size="0.14 0.14 0.17"/></geometry>
    </visual>
  </link>
</robot>
