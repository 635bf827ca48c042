<?xml version="1.0"?>
<!--
  KUKA LBR iiwa 14 R820 for drakevs: kinematics, limits and inertias of the published
  datasheet / Drake's iiwa14 URDF, with primitive visual geometry so that it loads offline.

  Frames: every link frame is parallel to the base frame at q = 0 (z up), so joint axes are
  z, y, z, -y, z, y, z. Heights at q = 0: joint 2 at 0.36 m, joint 4 at 0.78 m, joint 6 at 1.18 m,
  flange at 1.306 m above the base (iiwa_link_0).

  Camera: link "camera", welded 0.05 m along the flange z axis, axes parallel to the flange:
  camera z (optical axis) = flange z, camera x = flange x, camera y = flange y. At q = 0 it looks
  straight up with x = world x, y = world y.
-->
<robot name="iiwa14">
  <material name="Grey"><color rgba="0.4 0.4 0.4 1"/></material>
  <material name="Orange"><color rgba="1.0 0.4235 0.0392 1"/></material>
  <material name="Black"><color rgba="0.05 0.05 0.05 1"/></material>
  <link name="iiwa_link_0">
    <inertial>
      <origin xyz="-0.1 0 0.07" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.12" length="0.1575"/></geometry>
      <material name="Grey"/>
    </visual>
  </link>
  <joint name="iiwa_joint_1" type="revolute">
    <parent link="iiwa_link_0"/>
    <child link="iiwa_link_1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96705972839" upper="2.96705972839" velocity="1.4835298642" effort="320"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="iiwa_link_1">
    <inertial>
      <origin xyz="0 -0.03 0.12" rpy="0 0 0"/>
      <mass value="5.76"/>
      <inertia ixx="0.033" ixy="0" ixz="0" iyy="0.0333" iyz="0" izz="0.0123"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.2025"/></geometry>
      <material name="Grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.2025" rpy="0 0 0"/>
      <geometry><sphere radius="0.09"/></geometry>
      <material name="Grey"/>
    </visual>
  </link>
  <joint name="iiwa_joint_2" type="revolute">
    <parent link="iiwa_link_1"/>
    <child link="iiwa_link_2"/>
    <origin xyz="0 0 0.2025" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.09439510239" upper="2.09439510239" velocity="1.4835298642" effort="320"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="iiwa_link_2">
    <inertial>
      <origin xyz="-0.0003 0.042 0.059" rpy="0 0 0"/>
      <mass value="6.35"/>
      <inertia ixx="0.0305" ixy="0" ixz="0" iyy="0.011" iyz="0" izz="0.0304"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.2045"/></geometry>
      <material name="Orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.2045" rpy="0 0 0"/>
      <geometry><sphere radius="0.09"/></geometry>
      <material name="Orange"/>
    </visual>
  </link>
  <joint name="iiwa_joint_3" type="revolute">
    <parent link="iiwa_link_2"/>
    <child link="iiwa_link_3"/>
    <origin xyz="0 0 0.2045" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96705972839" upper="2.96705972839" velocity="1.74532925199" effort="176"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="iiwa_link_3">
    <inertial>
      <origin xyz="0 0.03 0.13" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.025" ixy="0" ixz="0" iyy="0.0238" iyz="0" izz="0.0076"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.2155"/></geometry>
      <material name="Grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.2155" rpy="0 0 0"/>
      <geometry><sphere radius="0.08"/></geometry>
      <material name="Grey"/>
    </visual>
  </link>
  <joint name="iiwa_joint_4" type="revolute">
    <parent link="iiwa_link_3"/>
    <child link="iiwa_link_4"/>
    <origin xyz="0 0 0.2155" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.09439510239" upper="2.09439510239" velocity="1.308996939" effort="176"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="iiwa_link_4">
    <inertial>
      <origin xyz="0 -0.034 0.067" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.017" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.0164"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.09225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.1845"/></geometry>
      <material name="Orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.1845" rpy="0 0 0"/>
      <geometry><sphere radius="0.08"/></geometry>
      <material name="Orange"/>
    </visual>
  </link>
  <joint name="iiwa_joint_5" type="revolute">
    <parent link="iiwa_link_4"/>
    <child link="iiwa_link_5"/>
    <origin xyz="0 0 0.1845" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96705972839" upper="2.96705972839" velocity="2.26892802759" effort="110"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="iiwa_link_5">
    <inertial>
      <origin xyz="-0.0001 -0.021 0.076" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.0087" iyz="0" izz="0.00449"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2155"/></geometry>
      <material name="Grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.2155" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="Grey"/>
    </visual>
  </link>
  <joint name="iiwa_joint_6" type="revolute">
    <parent link="iiwa_link_5"/>
    <child link="iiwa_link_6"/>
    <origin xyz="0 0 0.2155" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.09439510239" upper="2.09439510239" velocity="2.35619449019" effort="40"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="iiwa_link_6">
    <inertial>
      <origin xyz="0 0.0004 0.0006" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.0049" ixy="0" ixz="0" iyy="0.0036" iyz="0" izz="0.0047"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0405" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.081"/></geometry>
      <material name="Orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.081" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="Orange"/>
    </visual>
  </link>
  <joint name="iiwa_joint_7" type="revolute">
    <parent link="iiwa_link_6"/>
    <child link="iiwa_link_7"/>
    <origin xyz="0 0 0.081" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05432619099" upper="3.05432619099" velocity="2.35619449019" effort="40"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="iiwa_link_7">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.045"/></geometry>
      <material name="Grey"/>
    </visual>
  </link>
  <!-- Flange (media flange face), 0.045 m above the joint 7 frame: 1.306 m at q = 0. -->
  <joint name="iiwa_flange_joint" type="fixed">
    <parent link="iiwa_link_7"/>
    <child link="iiwa_flange"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
  <link name="iiwa_flange"/>
  <!-- Camera 0.05 m in front of the flange; its housing lies behind the optical centre so it
       never occludes the view. -->
  <joint name="camera_joint" type="fixed">
    <parent link="iiwa_flange"/>
    <child link="camera"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>
  <link name="camera">
    <visual>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.04"/></geometry>
      <material name="Black"/>
    </visual>
  </link>
  <transmission name="iiwa_tran_1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_motor_1"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="iiwa_tran_2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_motor_2"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="iiwa_tran_3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_3"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_motor_3"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="iiwa_tran_4">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_4"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_motor_4"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="iiwa_tran_5">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_5"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_motor_5"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="iiwa_tran_6">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_6"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_motor_6"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="iiwa_tran_7">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_7"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_motor_7"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
