<?xml version='1.0' encoding='utf-8'?>
<!-- A lab's 3-joint arm exoskeleton as exo-ilc reads it: a serial chain, physical inertias
     on every moving link, <limit effort> as each joint's torque limit; meshes are optional.
     (Made with exo-ilc urdf with body mass 70 kg, height 1.72 m, visuals removed.) -->
<robot name="lab_arm">
  <link name="shoulder_base"/>
  <link name="shoulder_fictive"/>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.0 0.0 -0.13948512000000002" rpy="0.0 -0.0 0.0"/>
      <mass value="1.96"/>
      <inertia ixx="0.016998762872662974" ixy="0.0" ixz="0.0" iyy="0.016998762872662974" iyz="0.0" izz="0.0018741173731724548"/>
    </inertial>
  </link>
  <link name="forearm_hand">
    <inertial>
      <origin xyz="0.0 0.0 -0.17126383999999997" rpy="0.0 -0.0 0.0"/>
      <mass value="1.5399999999999998"/>
      <inertia ixx="0.022210481059444846" ixy="0.0" ixz="0.0" iyy="0.022210481059444846" iyz="0.0" izz="0.0008647151870425472"/>
    </inertial>
  </link>
  <link name="fingertip"/>
  <joint name="shoulder_abduction" type="revolute">
    <parent link="shoulder_base"/>
    <child link="shoulder_fictive"/>
    <origin xyz="0.0 0.0 -0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="-1.0 0.0 0.0"/>
    <limit effort="40.0" velocity="8.0" lower="-0.7853981633974483" upper="3.141592653589793"/>
  </joint>
  <joint name="shoulder_flexion" type="revolute">
    <parent link="shoulder_fictive"/>
    <child link="upper_arm"/>
    <origin xyz="0.0 0.0 -0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="40.0" velocity="8.0" lower="-1.0471975511965976" upper="3.141592653589793"/>
  </joint>
  <joint name="elbow_flexion" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm_hand"/>
    <origin xyz="0.0 0.0 -0.31992" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="30.0" velocity="10.0" lower="-0.08726646259971647" upper="2.6179938779914944"/>
  </joint>
  <joint name="fingertip_fixed" type="fixed">
    <parent link="forearm_hand"/>
    <child link="fingertip"/>
    <origin xyz="0.0 0.0 -0.43687999999999994" rpy="0.0 -0.0 0.0"/>
  </joint>
</robot>
