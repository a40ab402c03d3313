<?xml version="1.0"?>
<robot name="puma560">
  <link name="base_link"/>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.0000000000000000000000000000000013122898098291254" iyz="0.00000000000000002143131898507868" izz="0.35"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.045500000000000006"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0.335915" rpy="0 -0 0"/>
      <geometry><cylinder radius="0.035" length="0.67183"/></geometry>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.792526803190927" upper="2.792526803190927" effort="0" velocity="0"/>
    <dynamics damping="5.8018217679508" friction="24.7313845" friction_negative="27.2358285" armature="0.784029968642"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.06799999999999996 0.006 0.2275" rpy="0 0 0"/>
      <mass value="17.4"/>
      <inertia ixx="0.13" ixy="-0.000000000000000004336808689942018" ixz="-0.00000000000000027755575615628914" iyy="0.5240000000000001" iyz="0" izz="0.5390000000000004"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.045500000000000006"/></geometry>
    </visual>
    <visual>
      <origin xyz="0.2159 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.4318"/></geometry>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.67183" rpy="1.5707963267948966 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7853981633974483" upper="3.9269908169872414" effort="0" velocity="0"/>
    <dynamics damping="9.496868641825001" friction="13.58469" friction_negative="7.654864999999999" armature="2.324814845"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0.07 0.16414999999999996" rpy="0 0 0"/>
      <mass value="4.8"/>
      <inertia ixx="0.06600000000000003" ixy="-0.0000000000000000008673617379884035" ixz="0.0000000000000000004336808689942018" iyy="0.012500000000000039" iyz="-0.000000000000000013877787807814457" izz="0.08600000000000001"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.045500000000000006"/></geometry>
    </visual>
    <visual>
      <origin xyz="0.01015 0 0.075025" rpy="0 0.13447179528216183 0"/>
      <geometry><cylinder radius="0.035" length="0.15141694918337245"/></geometry>
    </visual>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4318 0 0" rpy="0 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.9269908169872414" upper="0.7853981633974483" effort="0" velocity="0"/>
    <dynamics damping="3.9804259903721997" friction="7.0892316" friction_negative="5.639161499999999" armature="0.576873331938"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0.0000000000000000011634144591899857 0.45080000000000003" rpy="0 0 0"/>
      <mass value="0.82"/>
      <inertia ixx="0.001799999999999996" ixy="0" ixz="0" iyy="0.001799999999999996" iyz="-0.00000000000000000003061616997868376" izz="0.0013"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.045500000000000006"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0.2159" rpy="0 -0 0"/>
      <geometry><cylinder radius="0.035" length="0.4318"/></geometry>
    </visual>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.0203 0 0.15005" rpy="-1.5707963267948966 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.9198621771937625" upper="2.9670597283903604" effort="0" velocity="0"/>
    <dynamics damping="0.41164522969715195" friction="0.85160768" friction_negative="1.28501516" armature="0.19079062612368"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.34"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0003" iyz="-0.000000000000000000006123233995736769" izz="0.0004"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.045500000000000006"/></geometry>
    </visual>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.4318" rpy="1.5707963267948966 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7453292519943295" upper="1.7453292519943295" effort="0" velocity="0"/>
    <dynamics damping="0.42728302093540005" friction="0.6660069799999999" friction_negative="1.0428835" armature="0.17070629165700002"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.032" rpy="0 0 0"/>
      <mass value="0.09"/>
      <inertia ixx="0.00015000000000000001" ixy="0" ixz="0" iyy="0.00015000000000000001" iyz="0" izz="0.00004"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.045500000000000006"/></geometry>
    </visual>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.642575810304916" upper="4.642575810304916" effort="0" velocity="0"/>
    <dynamics damping="0.2158232532732" friction="0.30367656000000004" friction_negative="0.8052030000000001" armature="0.19406450566800004"/>
  </joint>
  <link name="flange"/>
  <joint name="flange_joint" type="fixed">
    <parent link="link6"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 -0 0"/>
  </joint>
</robot>
