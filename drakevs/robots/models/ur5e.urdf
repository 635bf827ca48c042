<?xml version="1.0"?>
<!--
  Universal Robots UR5e for drakevs, written from the published parameters with primitive geometry so that it
  loads offline: the standard Denavit-Hartenberg parameters (d1 0.1625, a2 -0.425, a3 -0.3922, d4 0.1333,
  d5 0.0997, d6 0.0996 m; alpha 90, 0, 0, 90, -90, 0 deg) and link masses of Universal Robots' DH page, joint
  ranges of its datasheet (+-360 deg; the elbow +-180 deg as in Universal Robots' ROS description), 180 deg/s on
  every joint, torques 150 N m (base, shoulder, elbow) and 28 N m (wrists). Inertias are those of solid cylinders
  along each link (radius as drawn), centred on the link: enough for the computed-torque joint loop, which uses
  this same model.

  Frames: link i's frame sits on joint i's axis (z), DH frame i-1 turned by q_i; joint i+1's origin is DH's
  Tz(d_i) Tx(a_i) Rx(alpha_i). tool0 is the flange: DH frame 6 (z out of the flange). No camera here: the
  robot description (ur5e.yaml) puts one on tool0.
-->
<robot name="ur5e">
  <material name="Grey"><color rgba="0.6 0.6 0.62 1"/></material>
  <material name="Blue"><color rgba="0.2 0.45 0.75 1"/></material>
  <link name="base_link">
    <inertial><origin xyz="0 0 0.04"/><mass value="4.0"/><inertia ixx="0.0061" ixy="0" ixz="0" iyy="0.0061" iyz="0" izz="0.0072"/></inertial>
    <visual><origin xyz="0 0 0.04"/><geometry><cylinder radius="0.075" length="0.08"/></geometry><material name="Grey"/></visual>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="150"/>
  </joint>
  <link name="shoulder_link">
    <inertial><origin xyz="0 0 0.08125"/><mass value="3.761"/><inertia ixx="0.011661058854166668" ixy="0" ixz="0" iyy="0.011661058854166668" iyz="0" izz="0.006769799999999999"/></inertial>
    <visual><origin xyz="0 0 0.08125" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.1625"/></geometry><material name="Blue"/></visual>
    <visual><geometry><cylinder radius="0.06899999999999999" length="0.132"/></geometry><material name="Grey"/></visual>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.1625" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="150"/>
  </joint>
  <link name="upper_arm_link">
    <inertial><origin xyz="-0.2125 0 0"/><mass value="8.058"/><inertia ixx="0.014504399999999999" ixy="0" ixz="0" iyy="0.12854188749999998" iyz="0" izz="0.12854188749999998"/></inertial>
    <visual><origin xyz="-0.2125 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.06" length="0.425"/></geometry><material name="Blue"/></visual>
    <visual><geometry><cylinder radius="0.06899999999999999" length="0.132"/></geometry><material name="Grey"/></visual>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.141592653589793" effort="150"/>
  </joint>
  <link name="forearm_link">
    <inertial><origin xyz="-0.1961 0 0"/><mass value="2.846"/><inertia ixx="0.0035575000000000003" ixy="0" ixz="0" iyy="0.038259925886666664" iyz="0" izz="0.038259925886666664"/></inertial>
    <visual><origin xyz="-0.1961 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.05" length="0.3922"/></geometry><material name="Blue"/></visual>
    <visual><geometry><cylinder radius="0.057499999999999996" length="0.11000000000000001"/></geometry><material name="Grey"/></visual>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="28"/>
  </joint>
  <link name="wrist_1_link">
    <inertial><origin xyz="0 0 0.06665"/><mass value="1.37"/><inertia ixx="0.0027221774416666665" ixy="0" ixz="0" iyy="0.0027221774416666665" iyz="0" izz="0.0013871250000000001"/></inertial>
    <visual><origin xyz="0 0 0.06665" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.1333"/></geometry><material name="Blue"/></visual>
    <visual><geometry><cylinder radius="0.05175" length="0.099"/></geometry><material name="Grey"/></visual>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.1333" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="28"/>
  </joint>
  <link name="wrist_2_link">
    <inertial><origin xyz="0 0 0.04985"/><mass value="1.3"/><inertia ixx="0.0017349680833333332" ixy="0" ixz="0" iyy="0.0017349680833333332" iyz="0" izz="0.00131625"/></inertial>
    <visual><origin xyz="0 0 0.04985" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.0997"/></geometry><material name="Blue"/></visual>
    <visual><geometry><cylinder radius="0.05175" length="0.099"/></geometry><material name="Grey"/></visual>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.0997" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="28"/>
  </joint>
  <link name="wrist_3_link">
    <inertial><origin xyz="0 0 0.0498"/><mass value="0.365"/><inertia ixx="0.00044773819999999995" ixy="0" ixz="0" iyy="0.00044773819999999995" iyz="0" izz="0.000292"/></inertial>
    <visual><origin xyz="0 0 0.0498" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.0996"/></geometry><material name="Blue"/></visual>
    <visual><geometry><cylinder radius="0.046" length="0.08800000000000001"/></geometry><material name="Grey"/></visual>
  </link>
  <joint name="flange" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.0996" rpy="0 0 0"/>
  </joint>
  <link name="tool0"/>
  <transmission name="shoulder_pan_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_pan_joint"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_pan_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="shoulder_lift_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_lift_joint"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_lift_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="elbow_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow_joint"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="elbow_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="wrist_1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_1_joint"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="wrist_1_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="wrist_2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_2_joint"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="wrist_2_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="wrist_3_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_3_joint"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="wrist_3_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
