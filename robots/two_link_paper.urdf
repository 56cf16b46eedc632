<?xml version="1.0"?>
<!-- The 2-link arm of Yang, Li & Tan (SPIE 12506, 2022), section 4; absmc docs/design.md §5.
     m1 = m2 = 1 kg, l1 = l2 = 1 m, each mass concentrated at its link's tip (a point mass:
     zero rotational inertia), joint angles from the horizontal. Both joints turn about -y,
     so a positive angle lifts the link from the +x axis toward +z (gravity is -z).
     The paper uses g = 9.8 m/s²; absmc sets it when it loads this file as "paper".
     Link bodies are massless; their cylinders are for the viewer only. -->
<robot name="two_link_paper">
  <material name="link"><color rgba="0.25 0.45 0.75 1"/></material>
  <material name="mass"><color rgba="0.85 0.35 0.2 1"/></material>

  <link name="base">
    <visual>
      <geometry><box size="0.12 0.12 0.12"/></geometry>
      <material name="link"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="200" velocity="10"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
      <material name="link"/>
    </visual>
    <visual>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.09"/></geometry>
      <material name="mass"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="200" velocity="10"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="1.0"/></geometry>
      <material name="link"/>
    </visual>
    <visual>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.09"/></geometry>
      <material name="mass"/>
    </visual>
  </link>

  <link name="tool"/>
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
  </joint>
</robot>
