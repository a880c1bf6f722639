<?xml version="1.0" encoding="utf-8"?>
<robot name="centauro_legs">
  <!-- Written by vsloco.controller.robot_description from its parameter table. -->
  <link name="pelvis">
    <inertial>
      <origin xyz="0.147375 0.002507 0.14985" rpy="0 0 0" />
      <mass value="64.892938" />
      <inertia ixx="4.668567" ixy="0.028519" ixz="-0.066246" iyy="5.279162" iyz="-0.013083" izz="3.345181" />
    </inertial>
  </link>
  <link name="hip1_1">
    <inertial>
      <origin xyz="0.0003595855 0.033338818 -0.059190309" rpy="0 0 0" />
      <mass value="2.3349153" />
      <inertia ixx="0.0068405374" ixy="1.8572633e-05" ixz="-4.8325972e-05" iyy="0.0026261815" iyz="0.0001564273" izz="0.0066933354" />
    </inertial>
  </link>
  <joint name="hip_yaw_1" type="revolute">
    <parent link="pelvis" />
    <child link="hip1_1" />
    <origin xyz="0.25 0.125 -0.0566" rpy="0.0 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="304.0" lower="-2.03" upper="2.51" velocity="8.8" />
  </joint>
  <link name="hip2_1">
    <inertial>
      <origin xyz="-4.6285952e-06 -0.2214019 0.03316685" rpy="0 0 0" />
      <mass value="3.4572118" />
      <inertia ixx="0.050469853" ixy="-7.7849387e-06" ixz="-9.220581e-06" iyy="0.008181597" iyz="0.0059796848" izz="0.048213809" />
    </inertial>
  </link>
  <joint name="hip_pitch_1" type="revolute">
    <parent link="hip1_1" />
    <child link="hip2_1" />
    <origin xyz="0.0 0.1146 -0.0625" rpy="1.57079632679 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="304.0" lower="-2.0226" upper="2.02748" velocity="8.8" />
  </joint>
  <link name="knee_1">
    <inertial>
      <origin xyz="0.00012063381 0.14620674 0.029740711" rpy="0 0 0" />
      <mass value="2.1199315" />
      <inertia ixx="0.018426403" ixy="2.8226636e-05" ixz="-2.9204348e-05" iyy="0.0047685615" iyz="-0.002640771" izz="0.017793722" />
    </inertial>
  </link>
  <joint name="knee_pitch_1" type="revolute">
    <parent link="hip2_1" />
    <child link="knee_1" />
    <origin xyz="0.0 -0.3 0.1182" rpy="3.14159265359 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="304.0" lower="-2.4056" upper="2.3994" velocity="8.8" />
  </joint>
  <link name="ankle1_1">
    <inertial>
      <origin xyz="0.00012360094 -0.06274712 -0.0049068453" rpy="0 0 0" />
      <mass value="1.4023368" />
      <inertia ixx="0.0049928829" ixy="5.7623557e-06" ixz="1.9606394e-05" iyy="0.0017621464" iyz="0.00045315091" izz="0.0048706328" />
    </inertial>
  </link>
  <joint name="ankle_pitch_1" type="revolute">
    <parent link="knee_1" />
    <child link="ankle1_1" />
    <origin xyz="0.0 0.2 0.10015" rpy="3.14159265359 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="147.0" lower="-2.4056" upper="2.3184" velocity="8.1" />
  </joint>
  <link name="ankle2_1">
    <inertial>
      <origin xyz="0.0018496706 -0.00051322371 -0.06730924" rpy="0 0 0" />
      <mass value="1.7656714" />
      <inertia ixx="0.0073976286" ixy="9.7557687e-07" ixz="-0.0002295255" iyy="0.0054434358" iyz="3.6337754e-05" izz="0.0043055053" />
    </inertial>
  </link>
  <joint name="ankle_yaw_1" type="revolute">
    <parent link="ankle1_1" />
    <child link="ankle2_1" />
    <origin xyz="0.0 -0.139 -0.00085" rpy="-1.57079632679 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="35.0" lower="-2.5626" upper="2.5384" velocity="20.0" />
  </joint>
  <link name="wheel_1">
    <inertial>
      <origin xyz="0.0 0.0 -0.0031155904" rpy="0 0 0" />
      <mass value="1.11164" />
      <inertia ixx="0.0028174054" ixy="0.0" ixz="0.0" iyy="0.0028175648" iyz="0.0" izz="0.0041817162" />
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.078" />
      </geometry>
    </collision>
  </link>
  <joint name="j_wheel_1" type="fixed">
    <parent link="ankle2_1" />
    <child link="wheel_1" />
    <origin xyz="0.0 0.0 -0.09835" rpy="1.57079632679 0.0 0.0" />
  </joint>
  <link name="hip1_2">
    <inertial>
      <origin xyz="0.0003595855 -0.033338818 -0.059190309" rpy="0 0 0" />
      <mass value="2.3349153" />
      <inertia ixx="0.0068405374" ixy="-1.8572633e-05" ixz="-4.8325972e-05" iyy="0.0026261815" iyz="-0.0001564273" izz="0.0066933354" />
    </inertial>
  </link>
  <joint name="hip_yaw_2" type="revolute">
    <parent link="pelvis" />
    <child link="hip1_2" />
    <origin xyz="0.25 -0.125 -0.0566" rpy="0.0 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="304.0" lower="-2.51" upper="2.03" velocity="8.8" />
  </joint>
  <link name="hip2_2">
    <inertial>
      <origin xyz="-4.6285952e-06 -0.2214019 -0.03316685" rpy="0 0 0" />
      <mass value="3.4572118" />
      <inertia ixx="0.050469853" ixy="-7.7849387e-06" ixz="9.220581e-06" iyy="0.008181597" iyz="-0.0059796848" izz="0.048213809" />
    </inertial>
  </link>
  <joint name="hip_pitch_2" type="revolute">
    <parent link="hip1_2" />
    <child link="hip2_2" />
    <origin xyz="0.0 -0.1146 -0.0625" rpy="1.57079632679 0.0 0.0" />
    <axis xyz="0 0 1" />
    <limit effort="304.0" lower="-2.0156" upper="2.0354" velocity="8.8" />
  </joint>
  <link name="knee_2">
    <inertial>
      <origin xyz="0.00012063381 0.14620674 -0.029740711" rpy="0 0 0" />
      <mass value="2.1199315" />
      <inertia ixx="0.018426403" ixy="2.8226636e-05" ixz="2.9204348e-05" iyy="0.0047685615" iyz="0.002640771" izz="0.017793722" />
    </inertial>
  </link>
  <joint name="knee_pitch_2" type="revolute">
    <parent link="hip2_2" />
    <child link="knee_2" />
    <origin xyz="0.0 -0.3 -0.1182" rpy="3.14159265359 0.0 0.0" />
    <axis xyz="0 0 1" />
    <limit effort="304.0" lower="-2.4006" upper="2.4034" velocity="8.8" />
  </joint>
  <link name="ankle1_2">
    <inertial>
      <origin xyz="0.00012360094 -0.06274712 0.0049068453" rpy="0 0 0" />
      <mass value="1.4023368" />
      <inertia ixx="0.0049928829" ixy="5.7623557e-06" ixz="-1.9606394e-05" iyy="0.0017621464" iyz="-0.00045315091" izz="0.0048706328" />
    </inertial>
  </link>
  <joint name="ankle_pitch_2" type="revolute">
    <parent link="knee_2" />
    <child link="ankle1_2" />
    <origin xyz="0.0 0.2 -0.10015" rpy="3.14159265359 0.0 0.0" />
    <axis xyz="0 0 1" />
    <limit effort="147.0" lower="-2.3266" upper="2.3914" velocity="8.1" />
  </joint>
  <link name="ankle2_2">
    <inertial>
      <origin xyz="0.0018496706 0.00051322371 -0.06730924" rpy="0 0 0" />
      <mass value="1.7656714" />
      <inertia ixx="0.0073976286" ixy="-9.7557687e-07" ixz="-0.0002295255" iyy="0.0054434358" iyz="-3.6337754e-05" izz="0.0043055053" />
    </inertial>
  </link>
  <joint name="ankle_yaw_2" type="revolute">
    <parent link="ankle1_2" />
    <child link="ankle2_2" />
    <origin xyz="0.0 -0.139 0.00085" rpy="-1.57079632679 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="35.0" lower="-2.5546" upper="2.5484" velocity="20.0" />
  </joint>
  <link name="wheel_2">
    <inertial>
      <origin xyz="0.0 0.0 0.0031155904" rpy="0 0 0" />
      <mass value="1.11164" />
      <inertia ixx="0.0028174054" ixy="0.0" ixz="-0.0" iyy="0.0028175648" iyz="-0.0" izz="0.0041817162" />
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.078" />
      </geometry>
    </collision>
  </link>
  <joint name="j_wheel_2" type="fixed">
    <parent link="ankle2_2" />
    <child link="wheel_2" />
    <origin xyz="0.0 -0.0 -0.09835" rpy="1.57079632679 0.0 0.0" />
  </joint>
  <link name="hip1_3">
    <inertial>
      <origin xyz="0.0003595855 0.033338818 -0.059190309" rpy="0 0 0" />
      <mass value="2.3349153" />
      <inertia ixx="0.0068405374" ixy="1.8572633e-05" ixz="-4.8325972e-05" iyy="0.0026261815" iyz="0.0001564273" izz="0.0066933354" />
    </inertial>
  </link>
  <joint name="hip_yaw_3" type="revolute">
    <parent link="pelvis" />
    <child link="hip1_3" />
    <origin xyz="-0.25 0.125 -0.0566" rpy="0.0 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="304.0" lower="-2.51" upper="2.03" velocity="8.8" />
  </joint>
  <link name="hip2_3">
    <inertial>
      <origin xyz="-4.6285952e-06 -0.2214019 0.03316685" rpy="0 0 0" />
      <mass value="3.4572118" />
      <inertia ixx="0.050469853" ixy="-7.7849387e-06" ixz="-9.220581e-06" iyy="0.008181597" iyz="0.0059796848" izz="0.048213809" />
    </inertial>
  </link>
  <joint name="hip_pitch_3" type="revolute">
    <parent link="hip1_3" />
    <child link="hip2_3" />
    <origin xyz="0.0 0.1146 -0.0625" rpy="1.57079632679 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="304.0" lower="-2.0126" upper="2.0384" velocity="8.8" />
  </joint>
  <link name="knee_3">
    <inertial>
      <origin xyz="0.00012063381 0.14620674 0.029740711" rpy="0 0 0" />
      <mass value="2.1199315" />
      <inertia ixx="0.018426403" ixy="2.8226636e-05" ixz="-2.9204348e-05" iyy="0.0047685615" iyz="-0.002640771" izz="0.017793722" />
    </inertial>
  </link>
  <joint name="knee_pitch_3" type="revolute">
    <parent link="hip2_3" />
    <child link="knee_3" />
    <origin xyz="0.0 -0.3 0.1182" rpy="3.14159265359 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="304.0" lower="-2.4056" upper="2.4064" velocity="8.8" />
  </joint>
  <link name="ankle1_3">
    <inertial>
      <origin xyz="0.00012360094 -0.06274712 -0.0049068453" rpy="0 0 0" />
      <mass value="1.4023368" />
      <inertia ixx="0.0049928829" ixy="5.7623557e-06" ixz="1.9606394e-05" iyy="0.0017621464" iyz="0.00045315091" izz="0.0048706328" />
    </inertial>
  </link>
  <joint name="ankle_pitch_3" type="revolute">
    <parent link="knee_3" />
    <child link="ankle1_3" />
    <origin xyz="0.0 0.2 0.10015" rpy="3.14159265359 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="147.0" lower="-2.4696" upper="2.4464" velocity="8.1" />
  </joint>
  <link name="ankle2_3">
    <inertial>
      <origin xyz="0.0018496706 -0.00051322371 -0.06730924" rpy="0 0 0" />
      <mass value="1.7656714" />
      <inertia ixx="0.0073976286" ixy="9.7557687e-07" ixz="-0.0002295255" iyy="0.0054434358" iyz="3.6337754e-05" izz="0.0043055053" />
    </inertial>
  </link>
  <joint name="ankle_yaw_3" type="revolute">
    <parent link="ankle1_3" />
    <child link="ankle2_3" />
    <origin xyz="0.0 -0.139 -0.00085" rpy="-1.57079632679 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="35.0" lower="-2.5606" upper="2.5454" velocity="20.0" />
  </joint>
  <link name="wheel_3">
    <inertial>
      <origin xyz="0.0 0.0 -0.0031155904" rpy="0 0 0" />
      <mass value="1.11164" />
      <inertia ixx="0.0028174054" ixy="0.0" ixz="0.0" iyy="0.0028175648" iyz="0.0" izz="0.0041817162" />
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.078" />
      </geometry>
    </collision>
  </link>
  <joint name="j_wheel_3" type="fixed">
    <parent link="ankle2_3" />
    <child link="wheel_3" />
    <origin xyz="0.0 0.0 -0.09835" rpy="1.57079632679 0.0 0.0" />
  </joint>
  <link name="hip1_4">
    <inertial>
      <origin xyz="0.0003595855 -0.033338818 -0.059190309" rpy="0 0 0" />
      <mass value="2.3349153" />
      <inertia ixx="0.0068405374" ixy="-1.8572633e-05" ixz="-4.8325972e-05" iyy="0.0026261815" iyz="-0.0001564273" izz="0.0066933354" />
    </inertial>
  </link>
  <joint name="hip_yaw_4" type="revolute">
    <parent link="pelvis" />
    <child link="hip1_4" />
    <origin xyz="-0.25 -0.125 -0.0566" rpy="0.0 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="304.0" lower="-2.03" upper="2.51" velocity="8.8" />
  </joint>
  <link name="hip2_4">
    <inertial>
      <origin xyz="-4.6285952e-06 -0.2214019 -0.03316685" rpy="0 0 0" />
      <mass value="3.4572118" />
      <inertia ixx="0.050469853" ixy="-7.7849387e-06" ixz="9.220581e-06" iyy="0.008181597" iyz="-0.0059796848" izz="0.048213809" />
    </inertial>
  </link>
  <joint name="hip_pitch_4" type="revolute">
    <parent link="hip1_4" />
    <child link="hip2_4" />
    <origin xyz="0.0 -0.1146 -0.0625" rpy="1.57079632679 0.0 0.0" />
    <axis xyz="0 0 1" />
    <limit effort="304.0" lower="-2.0326" upper="2.0524" velocity="8.8" />
  </joint>
  <link name="knee_4">
    <inertial>
      <origin xyz="0.00012063381 0.14620674 -0.029740711" rpy="0 0 0" />
      <mass value="2.1199315" />
      <inertia ixx="0.018426403" ixy="2.8226636e-05" ixz="2.9204348e-05" iyy="0.0047685615" iyz="0.002640771" izz="0.017793722" />
    </inertial>
  </link>
  <joint name="knee_pitch_4" type="revolute">
    <parent link="hip2_4" />
    <child link="knee_4" />
    <origin xyz="0.0 -0.3 -0.1182" rpy="3.14159265359 0.0 0.0" />
    <axis xyz="0 0 1" />
    <limit effort="304.0" lower="-2.4176" upper="2.3884" velocity="8.8" />
  </joint>
  <link name="ankle1_4">
    <inertial>
      <origin xyz="0.00012360094 -0.06274712 0.0049068453" rpy="0 0 0" />
      <mass value="1.4023368" />
      <inertia ixx="0.0049928829" ixy="5.7623557e-06" ixz="-1.9606394e-05" iyy="0.0017621464" iyz="-0.00045315091" izz="0.0048706328" />
    </inertial>
  </link>
  <joint name="ankle_pitch_4" type="revolute">
    <parent link="knee_4" />
    <child link="ankle1_4" />
    <origin xyz="0.0 0.2 -0.10015" rpy="3.14159265359 0.0 0.0" />
    <axis xyz="0 0 1" />
    <limit effort="147.0" lower="-2.3426" upper="2.3934" velocity="8.1" />
  </joint>
  <link name="ankle2_4">
    <inertial>
      <origin xyz="0.0018496706 0.00051322371 -0.06730924" rpy="0 0 0" />
      <mass value="1.7656714" />
      <inertia ixx="0.0073976286" ixy="-9.7557687e-07" ixz="-0.0002295255" iyy="0.0054434358" iyz="-3.6337754e-05" izz="0.0043055053" />
    </inertial>
  </link>
  <joint name="ankle_yaw_4" type="revolute">
    <parent link="ankle1_4" />
    <child link="ankle2_4" />
    <origin xyz="0.0 -0.139 0.00085" rpy="-1.57079632679 0.0 0.0" />
    <axis xyz="0 0 -1" />
    <limit effort="35.0" lower="-2.6046" upper="2.5514" velocity="20.0" />
  </joint>
  <link name="wheel_4">
    <inertial>
      <origin xyz="0.0 0.0 0.0031155904" rpy="0 0 0" />
      <mass value="1.11164" />
      <inertia ixx="0.0028174054" ixy="0.0" ixz="-0.0" iyy="0.0028175648" iyz="-0.0" izz="0.0041817162" />
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.078" />
      </geometry>
    </collision>
  </link>
  <joint name="j_wheel_4" type="fixed">
    <parent link="ankle2_4" />
    <child link="wheel_4" />
    <origin xyz="0.0 -0.0 -0.09835" rpy="1.57079632679 0.0 0.0" />
  </joint>
</robot>
