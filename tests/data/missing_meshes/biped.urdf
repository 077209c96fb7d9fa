<?xml version="1.0"?>
<!-- Made for stride's tests: a small biped whose collision meshes are not shipped. -->
<robot name="biped">
  <link name="pelvis">
    <inertial><origin xyz="0 0 0.1" rpy="0 0 0"/><mass value="10"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.05"/></inertial>
    <collision><geometry><mesh filename="package://biped_description/meshes/pelvis.stl"/></geometry></collision>
  </link>
  <link name="torso">
    <inertial><origin xyz="0 0 0.2" rpy="0 0 0"/><mass value="20"/><inertia ixx="0.2" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.1"/></inertial>
    <collision><origin xyz="0 0 0.2" rpy="0 0 0"/><geometry><box size="0.2 0.3 0.4"/></geometry></collision>
  </link>
  <link name="l_thigh">
    <inertial><origin xyz="0 0 -0.2" rpy="0 0 0"/><mass value="5"/><inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.025"/></inertial>
    <collision><geometry><mesh filename="package://biped_description/meshes/l_thigh.dae"/></geometry></collision>
  </link>
  <link name="l_shin">
    <inertial><origin xyz="0 0 -0.2" rpy="0 0 0"/><mass value="3"/><inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.015"/></inertial>
    <collision><geometry><mesh filename="../meshes/l_shin.stl"/></geometry></collision>
  </link>
  <link name="l_foot_link">
    <inertial><origin xyz="0.03 0 -0.03" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.005"/></inertial>
    <collision><origin xyz="0.03 0 -0.03" rpy="0 0 0"/><geometry><box size="0.2 0.1 0.05"/></geometry></collision>
  </link>
  <link name="l_sole">
    
  </link>
  <link name="r_thigh">
    <inertial><origin xyz="0 0 -0.2" rpy="0 0 0"/><mass value="5"/><inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.025"/></inertial>
    <collision><geometry><mesh filename="package://biped_description/meshes/r_thigh.dae"/></geometry></collision>
  </link>
  <link name="r_shin">
    <inertial><origin xyz="0 0 -0.2" rpy="0 0 0"/><mass value="3"/><inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.015"/></inertial>
    <collision><geometry><mesh filename="../meshes/r_shin.stl"/></geometry></collision>
  </link>
  <link name="r_foot_link">
    <inertial><origin xyz="0.03 0 -0.03" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.005"/></inertial>
    <collision><origin xyz="0.03 0 -0.03" rpy="0 0 0"/><geometry><box size="0.2 0.1 0.05"/></geometry></collision>
  </link>
  <link name="r_sole">
    
  </link>
  <joint name="torso_joint" type="revolute">
    <parent link="pelvis"/><child link="torso"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1.5" upper="1.5" effort="100" velocity="5"/>
  </joint>
  <joint name="l_hip" type="revolute">
    <parent link="pelvis"/><child link="l_thigh"/>
    <origin xyz="0 0.1 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="100" velocity="5"/>
  </joint>
  <joint name="l_knee" type="revolute">
    <parent link="l_thigh"/><child link="l_shin"/>
    <origin xyz="0 0 -0.4" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="100" velocity="5"/>
  </joint>
  <joint name="l_ankle" type="revolute">
    <parent link="l_shin"/><child link="l_foot_link"/>
    <origin xyz="0 0 -0.4" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="100" velocity="5"/>
  </joint>
  <joint name="l_sole_joint" type="fixed">
    <parent link="l_foot_link"/><child link="l_sole"/>
    <origin xyz="0 0 -0.05" rpy="0 0 0"/>
  </joint>
  <joint name="r_hip" type="revolute">
    <parent link="pelvis"/><child link="r_thigh"/>
    <origin xyz="0 -0.1 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="100" velocity="5"/>
  </joint>
  <joint name="r_knee" type="revolute">
    <parent link="r_thigh"/><child link="r_shin"/>
    <origin xyz="0 0 -0.4" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="100" velocity="5"/>
  </joint>
  <joint name="r_ankle" type="revolute">
    <parent link="r_shin"/><child link="r_foot_link"/>
    <origin xyz="0 0 -0.4" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="100" velocity="5"/>
  </joint>
  <joint name="r_sole_joint" type="fixed">
    <parent link="r_foot_link"/><child link="r_sole"/>
    <origin xyz="0 0 -0.05" rpy="0 0 0"/>
  </joint>
</robot>
