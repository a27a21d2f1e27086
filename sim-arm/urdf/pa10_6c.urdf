<?xml version="1.0"?>
<!-- The Mitsubishi PA10-6C as a URDF chain, derived from sim-arm's DH table
     (ArmModel::pa10_6c, arms/pa10-6c.toml). The DH rows
       S1: theta 90 d 0.317 alpha 90;  S2: theta 90 a 0.450;  E1: theta 90 alpha 90;
       E2: d 0.480 alpha -90;  W1: alpha 90;  W2: d 0.070, tool Rz(90)
     compose to Tz(0.317) Rz(S1) Rx(S2) Tz(0.450) Rx(E1) Rz(E2) Tz(0.480) Rx(W1) Rz(W2)
     Tz(0.070): one joint per DH row, its axis z or x of the link frame, the link lengths
     as origins, the flange a fixed joint. Limits and speeds are the DH model's, in
     radians and rad/s (57 and 114 deg/s). -->
<robot name="Mitsubishi PA10-6C">
  <link name="base_link"/>
  <link name="s1_link"/>
  <link name="s2_link"/>
  <link name="e1_link"/>
  <link name="e2_link"/>
  <link name="w1_link"/>
  <link name="w2_link"/>
  <link name="flange"/>
  <joint name="S1" type="revolute">
    <parent link="base_link"/>
    <child link="s1_link"/>
    <origin xyz="0 0 0.317" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0892327760299634" upper="3.0892327760299634" effort="100" velocity="0.9948376736367679"/>
  </joint>
  <joint name="S2" type="revolute">
    <parent link="s1_link"/>
    <child link="s2_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.5882496193148399" upper="1.5882496193148399" effort="100" velocity="0.9948376736367679"/>
  </joint>
  <joint name="E1" type="revolute">
    <parent link="s2_link"/>
    <child link="e1_link"/>
    <origin xyz="0 0 0.450" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.3911010752322315" upper="2.3911010752322315" effort="100" velocity="1.9896753472735358"/>
  </joint>
  <joint name="E2" type="revolute">
    <parent link="e1_link"/>
    <child link="e2_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.4505895925855405" upper="4.4505895925855405" effort="100" velocity="1.9896753472735358"/>
  </joint>
  <joint name="W1" type="revolute">
    <parent link="e2_link"/>
    <child link="w1_link"/>
    <origin xyz="0 0 0.480" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.8797932657906435" upper="2.8797932657906435" effort="100" velocity="1.9896753472735358"/>
  </joint>
  <joint name="W2" type="revolute">
    <parent link="w1_link"/>
    <child link="w2_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.4505895925855405" upper="4.4505895925855405" effort="100" velocity="1.9896753472735358"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="w2_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0.070" rpy="0 0 0"/>
  </joint>
</robot>
