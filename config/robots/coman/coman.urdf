<?xml version="1.0"?>
<!--
  COMAN (IIT compliant humanoid) as used in Faraji et al., RSS 2014: 23 revolute joints
  (3 waist, 4 per arm, 6 per leg), floating base at the pelvis link "Waist".

  Written for comand from the facts of the IIT coman_urdf description (BSD-3, E. Mingo Hoffman and
  A. Rocchi, ../shared/reference/coman/): link masses, CoM positions and inertias (about the CoM, in
  link axes), joint placements, axes and position limits, foot box, IMU and sole frames.
  Differences from that description, on purpose:
    * The forearm rotation and the two wrist joints (absent on the paper's robot) are fixed joints;
      their links (forearm, wrist motors, soft hand) keep their mass and inertia.
    * No meshes. Visuals (for viewers, docs/viewer.md) repeat the collision primitives and add a
      sphere at the centre of mass of each link of 0.15 kg or more without one (motors), and a
      sphere for the head (its masses sit high above the neck, where no sphere should float).
      Collision from primitives: feet are boxes whose bottom face lies on the sole frame
      (the IIT box hung 2 cm below the sole); pelvis, torso, thighs, shanks, upper arms, forearms
      and hands have coarse boxes/cylinders/spheres for ground contact after a fall. Links without
      a <collision> (hip motors, ankle motors, shoulder motors, waist motors, head) never touch.
      Self-collision is not modelled (simulators should disable it unless asked).
    * Torque and velocity limits are realistic values, not the IIT placeholders (all 50 N m, 4 rad/s,
      "fake" by their own comment). Source and choice are given in the LIMITS note below.
    * Joint damping/friction are small values typical of harmonic-drive joints under torque control
      (the IIT 3.0 N m s/rad is a simulator stabiliser, not a property of the robot).
    * Frames kept: torso, imu_link, l_ankle/r_ankle, l_sole/r_sole, l_toe/r_toe, l_wrist/r_wrist.
      Dropped: base_link (the floating base is Waist itself), foot corner frames (the sole rectangle
      lives in robot.yaml), the Xtion camera frame "gaze" (its masses are kept as "Head").

  LIMITS. Peak joint torques of COMAN are reported in Tsagarakis et al., "Compliant humanoid COMAN:
  optimal joint stiffness tuning for modal frequency control", ICRA 2013 (Table I) and in the COMAN
  description papers (Colasanto/Tsagarakis et al.). Those tables could not be consulted while this
  file was written (no network); the values below are chosen from the order of magnitude those papers
  give (leg and waist actuators of 40-55 N m peak, smaller arm units) and are NOT verified numbers:
    hip/knee/ankle sagittal (series-elastic pitch joints) 55 N m; hip and ankle lateral 50 N m;
    hip yaw 30 N m; waist lateral/sagittal 50 N m, waist yaw 30 N m; shoulder sagittal/lateral 30 N m,
    shoulder yaw 20 N m, elbow 25 N m.
  Velocity limit 6 rad/s everywhere: brushless motor of ~6000 rpm behind a 100:1 harmonic drive
  (no-load output speed ~6.3 rad/s). Standing needs ~10-20 N m at knee and hip, walking < 40 N m.
  Dynamics: damping 0.1 N m s/rad and Coulomb friction 0.05 N m on every joint (residual friction
  of a torque-controlled harmonic-drive joint).

  Units: metres, kilograms, radians. Axes: x forward, y left, z up in the zero posture.
-->
<robot name="coman">

  <!-- ================================================================================ -->
  <!-- Pelvis: the floating base. Origin midway between the hip sagittal axes.          -->
  <!-- ================================================================================ -->
  <link name="Waist">
    <inertial>
      <origin xyz="-0.026391145 -5.8216364e-4 0.052632312" rpy="0 0 0"/>
      <mass value="1.8008695"/>
      <inertia ixx="0.0051032982" ixy="-5.7170981e-5" ixz="0.0016920543"
               iyy="0.006241636" iyz="1.7225949e-5" izz="0.0024517762"/>
    </inertial>
    <collision>
      <origin xyz="-0.02 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.12 0.18 0.10"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.02 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.12 0.18 0.10"/></geometry>
      <material name="comand_body"><color rgba="0.75 0.75 0.78 1"/></material>
    </visual>
  </link>

  <!-- IMU (pelvis). Sensor axes: x backward, y left, z down (rotated pi about y). -->
  <link name="imu_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.0e-6" ixy="0" ixz="0" iyy="1.0e-6" iyz="0" izz="1.0e-6"/>
    </inertial>
  </link>
  <joint name="imu_joint" type="fixed">
    <parent link="Waist"/>
    <child link="imu_link"/>
    <origin xyz="-0.072 -0.0068 0.044" rpy="0 3.14159265359 0"/>
  </joint>

  <!-- ================================================================================ -->
  <!-- Waist: lateral (axis tilted 20 deg in the x-z plane), sagittal, yaw; then torso. -->
  <!-- ================================================================================ -->
  <link name="DWL">
    <inertial>
      <origin xyz="4.2999707e-4 -0.0097650317 0.033011157" rpy="0 0 0"/>
      <mass value="0.54588774"/>
      <inertia ixx="9.7126578e-4" ixy="-7.2101244e-7" ixz="1.1440119e-6"
               iyy="7.4686706e-4" iyz="-1.7450917e-4" izz="6.2196235e-4"/>
    </inertial>
    <visual>
      <origin xyz="4.2999707e-4 -0.0097650317 0.033011157" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="WaistLat" type="revolute">
    <parent link="Waist"/>
    <child link="DWL"/>
    <origin xyz="0.020281504 0 0.11912053" rpy="0 0 0"/>
    <axis xyz="0.93969262078 0 0.34202014332"/>
    <limit lower="-0.5236" upper="0.5235" effort="50" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="DWS">
    <inertial>
      <origin xyz="-0.0021273416 0.0033575235 -0.0010076896" rpy="0 0 0"/>
      <mass value="0.75398402"/>
      <inertia ixx="3.4093348e-4" ixy="-6.2120042e-6" ixz="-1.3863473e-6"
               iyy="3.9581916e-4" iyz="1.443019e-6" izz="3.7449753e-4"/>
    </inertial>
    <visual>
      <origin xyz="-0.0021273416 0.0033575235 -0.0010076896" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="WaistSag" type="revolute">
    <parent link="DWL"/>
    <child link="DWS"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.3491" upper="0.8727" effort="50" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="DWYTorso">
    <inertial>
      <origin xyz="-0.0358501 1.8286043e-5 0.117557148" rpy="0 0 0"/>
      <mass value="6.3617175"/>
      <inertia ixx="0.034089342" ixy="-9.8308572e-6" ixz="-7.564929e-4"
               iyy="0.030117357" iyz="6.2443771e-6" izz="0.025296582"/>
    </inertial>
    <collision>
      <origin xyz="-0.03 0 0.10" rpy="0 0 0"/>
      <geometry><box size="0.14 0.20 0.20"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.03 0 0.10" rpy="0 0 0"/>
      <geometry><box size="0.14 0.20 0.20"/></geometry>
      <material name="comand_body"><color rgba="0.75 0.75 0.78 1"/></material>
    </visual>
  </link>
  <joint name="WaistYaw" type="revolute">
    <parent link="DWS"/>
    <child link="DWYTorso"/>
    <origin xyz="0 0 0.04749999" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.3963" upper="1.3962" effort="30" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <!-- Torso frame: between the shoulder sagittal axes (a frame, no mass). -->
  <link name="torso"/>
  <joint name="torso_joint" type="fixed">
    <parent link="DWYTorso"/>
    <child link="torso"/>
    <origin xyz="-0.014976504 0 0.15770847" rpy="0 0 0"/>
  </joint>

  <!-- Head: Xtion depth camera body and camera (fixed mass on the torso). -->
  <link name="Head">
    <inertial>
      <origin xyz="0.047 0 0.40" rpy="0 0 0"/>
      <mass value="0.39"/>
      <inertia ixx="0.01" ixy="3.34e-7" ixz="-2.66e-4" iyy="0.009" iyz="1.97e-6" izz="5.1e-4"/>
    </inertial>
    <visual>
      <origin xyz="0.03 0 0.09" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="head_joint" type="fixed">
    <parent link="DWYTorso"/>
    <child link="Head"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="HeadCamera">
    <inertial>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="5.3e-4" ixy="0" ixz="0" iyy="8.0e-5" iyz="0" izz="5.3e-4"/>
    </inertial>
  </link>
  <joint name="head_camera_joint" type="fixed">
    <parent link="Head"/>
    <child link="HeadCamera"/>
    <origin xyz="0.071 0 0.591" rpy="0 0 0"/>
  </joint>

  <!-- ================================================================================ -->
  <!-- Right arm: shoulder sagittal, lateral, yaw, elbow; forearm, wrist, hand fixed.   -->
  <!-- ================================================================================ -->
  <link name="RShp">
    <inertial>
      <origin xyz="0.0099500565 -0.038682024 1.6446924e-4" rpy="0 0 0"/>
      <mass value="0.56782202"/>
      <inertia ixx="7.8337456e-4" ixy="1.9035768e-4" ixz="-3.0037676e-6"
               iyy="6.3399921e-4" iyz="4.3840774e-6" izz="0.001008054"/>
    </inertial>
    <visual>
      <origin xyz="0.0099500565 -0.038682024 1.6446924e-4" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="RShSag" type="revolute">
    <parent link="DWYTorso"/>
    <child link="RShp"/>
    <origin xyz="-0.014976504 -0.0825 0.15770847" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.4034" upper="1.6581" effort="30" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="RShr">
    <inertial>
      <origin xyz="-0.0038936743 2.2022151e-6 -0.0048616005" rpy="0 0 0"/>
      <mass value="0.77683752"/>
      <inertia ixx="4.5812904e-4" ixy="-2.4111086e-7" ixz="9.2521185e-6"
               iyy="4.3089204e-4" iyz="-4.721695e-7" izz="3.4174855e-4"/>
    </inertial>
    <visual>
      <origin xyz="-0.0038936743 2.2022151e-6 -0.0048616005" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="RShLat" type="revolute">
    <parent link="RShp"/>
    <child link="RShr"/>
    <origin xyz="0 -0.0733 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.094" upper="0.31415" effort="30" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="RShy">
    <inertial>
      <origin xyz="0.0022714213 -0.0071091517 -0.057455221" rpy="0 0 0"/>
      <mass value="1.0462304"/>
      <inertia ixx="0.0030934574" ixy="6.6702837e-5" ixz="3.0222291e-4"
               iyy="0.0029181573" iyz="-5.2663661e-4" izz="8.0830389e-4"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.10"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 -0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.10"/></geometry>
      <material name="comand_body"><color rgba="0.75 0.75 0.78 1"/></material>
    </visual>
  </link>
  <joint name="RShYaw" type="revolute">
    <parent link="RShr"/>
    <child link="RShy"/>
    <origin xyz="0 0 -0.04480847" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="20" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="RElb">
    <inertial>
      <origin xyz="-6.5553403e-4 -9.3464748e-4 -9.3101289e-4" rpy="0 0 0"/>
      <mass value="0.63306933"/>
      <inertia ixx="2.2599075e-4" ixy="-2.637647e-7" ixz="-9.8007285e-6"
               iyy="2.7781302e-4" iyz="-2.0435288e-6" izz="2.1878992e-4"/>
    </inertial>
    <visual>
      <origin xyz="-6.5553403e-4 -9.3464748e-4 -9.3101289e-4" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="RElbj" type="revolute">
    <parent link="RShy"/>
    <child link="RElb"/>
    <origin xyz="0.015 0 -0.13519153" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3562" upper="0.0" effort="25" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="RForearm">
    <inertial>
      <origin xyz="0 0 -0.0282" rpy="0 0 0"/>
      <mass value="0.93351655"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.14"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.14"/></geometry>
      <material name="comand_body"><color rgba="0.75 0.75 0.78 1"/></material>
    </visual>
  </link>
  <joint name="RForearmPlate" type="fixed">
    <parent link="RElb"/>
    <child link="RForearm"/>
    <origin xyz="-0.015 0 -0.1078" rpy="0 0 0"/>
  </joint>

  <link name="RWrMot2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.26070556"/>
      <inertia ixx="1.32e-4" ixy="0" ixz="0" iyy="1.32e-4" iyz="0" izz="5.213e-5"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="RWrj1" type="fixed">
    <parent link="RForearm"/>
    <child link="RWrMot2"/>
    <origin xyz="0 0 -0.08688" rpy="0 0 0"/>
  </joint>

  <link name="RWrMot3">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.054007518"/>
      <inertia ixx="2.16e-5" ixy="0" ixz="0" iyy="2.16e-5" iyz="0" izz="2.16e-5"/>
    </inertial>
  </link>
  <joint name="RWrj2" type="fixed">
    <parent link="RWrMot2"/>
    <child link="RWrMot3"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="r_wrist"/>
  <joint name="r_wrist_joint" type="fixed">
    <parent link="RWrMot3"/>
    <child link="r_wrist"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="RSoftHand">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
      <material name="comand_body"><color rgba="0.75 0.75 0.78 1"/></material>
    </visual>
  </link>
  <joint name="r_handj" type="fixed">
    <parent link="RWrMot3"/>
    <child link="RSoftHand"/>
    <origin xyz="0 0 -0.07" rpy="0 0 0"/>
  </joint>

  <!-- ================================================================================ -->
  <!-- Left arm: mirror of the right arm (y and the y-products of inertia negated).     -->
  <!-- ================================================================================ -->
  <link name="LShp">
    <inertial>
      <origin xyz="0.0099500565 0.038682024 1.6446924e-4" rpy="0 0 0"/>
      <mass value="0.56782202"/>
      <inertia ixx="7.8337456e-4" ixy="-1.9035768e-4" ixz="-3.0037676e-6"
               iyy="6.3399921e-4" iyz="-4.3840774e-6" izz="0.001008054"/>
    </inertial>
    <visual>
      <origin xyz="0.0099500565 0.038682024 1.6446924e-4" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="LShSag" type="revolute">
    <parent link="DWYTorso"/>
    <child link="LShp"/>
    <origin xyz="-0.014976504 0.0825 0.15770847" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.4034" upper="1.6581" effort="30" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="LShr">
    <inertial>
      <origin xyz="-0.0038936743 -2.2022151e-6 -0.0048616005" rpy="0 0 0"/>
      <mass value="0.77683752"/>
      <inertia ixx="4.5812904e-4" ixy="2.4111086e-7" ixz="9.2521185e-6"
               iyy="4.3089204e-4" iyz="4.721695e-7" izz="3.4174855e-4"/>
    </inertial>
    <visual>
      <origin xyz="-0.0038936743 -2.2022151e-6 -0.0048616005" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="LShLat" type="revolute">
    <parent link="LShp"/>
    <child link="LShr"/>
    <origin xyz="0 0.0733 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.31415" upper="2.094" effort="30" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="LShy">
    <inertial>
      <origin xyz="0.0022714213 0.0071091517 -0.057455221" rpy="0 0 0"/>
      <mass value="1.0462304"/>
      <inertia ixx="0.0030934574" ixy="-6.6702837e-5" ixz="3.0222291e-4"
               iyy="0.0029181573" iyz="5.2663661e-4" izz="8.0830389e-4"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.10"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 -0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.10"/></geometry>
      <material name="comand_body"><color rgba="0.75 0.75 0.78 1"/></material>
    </visual>
  </link>
  <joint name="LShYaw" type="revolute">
    <parent link="LShr"/>
    <child link="LShy"/>
    <origin xyz="0 0 -0.04480847" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="20" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="LElb">
    <inertial>
      <origin xyz="-6.5553403e-4 9.3464748e-4 -9.3101289e-4" rpy="0 0 0"/>
      <mass value="0.63306933"/>
      <inertia ixx="2.2599075e-4" ixy="2.637647e-7" ixz="-9.8007285e-6"
               iyy="2.7781302e-4" iyz="2.0435288e-6" izz="2.1878992e-4"/>
    </inertial>
    <visual>
      <origin xyz="-6.5553403e-4 9.3464748e-4 -9.3101289e-4" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="LElbj" type="revolute">
    <parent link="LShy"/>
    <child link="LElb"/>
    <origin xyz="0.015 0 -0.13519153" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3562" upper="0.0" effort="25" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="LForearm">
    <inertial>
      <origin xyz="0 0 -0.0282" rpy="0 0 0"/>
      <mass value="0.93351655"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.14"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.14"/></geometry>
      <material name="comand_body"><color rgba="0.75 0.75 0.78 1"/></material>
    </visual>
  </link>
  <joint name="LForearmPlate" type="fixed">
    <parent link="LElb"/>
    <child link="LForearm"/>
    <origin xyz="-0.015 0 -0.1078" rpy="0 0 0"/>
  </joint>

  <link name="LWrMot2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.26070556"/>
      <inertia ixx="1.32e-4" ixy="0" ixz="0" iyy="1.32e-4" iyz="0" izz="5.213e-5"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="LWrj1" type="fixed">
    <parent link="LForearm"/>
    <child link="LWrMot2"/>
    <origin xyz="0 0 -0.08688" rpy="0 0 0"/>
  </joint>

  <link name="LWrMot3">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.054007518"/>
      <inertia ixx="2.16e-5" ixy="0" ixz="0" iyy="2.16e-5" iyz="0" izz="2.16e-5"/>
    </inertial>
  </link>
  <joint name="LWrj2" type="fixed">
    <parent link="LWrMot2"/>
    <child link="LWrMot3"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="l_wrist"/>
  <joint name="l_wrist_joint" type="fixed">
    <parent link="LWrMot3"/>
    <child link="l_wrist"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="LSoftHand">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
      <material name="comand_body"><color rgba="0.75 0.75 0.78 1"/></material>
    </visual>
  </link>
  <joint name="l_handj" type="fixed">
    <parent link="LWrMot3"/>
    <child link="LSoftHand"/>
    <origin xyz="0 0 -0.07" rpy="0 0 0"/>
  </joint>

  <!-- ================================================================================ -->
  <!-- Right leg: hip sagittal, lateral, yaw, knee, ankle lateral, ankle sagittal.      -->
  <!-- Hip 0.0726 m off the midline; thigh 0.2258 m, shank 0.201 m, ankle 0.09 m high.  -->
  <!-- ================================================================================ -->
  <link name="RHipMot">
    <inertial>
      <origin xyz="-3.269678e-4 -0.023587321 -2.6496509e-4" rpy="0 0 0"/>
      <mass value="0.89258227"/>
      <inertia ixx="4.7672294e-4" ixy="-3.9936567e-6" ixz="-2.4802574e-6"
               iyy="5.458038e-4" iyz="-3.3389575e-6" izz="5.126859e-4"/>
    </inertial>
    <visual>
      <origin xyz="-3.269678e-4 -0.023587321 -2.6496509e-4" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="RHipSag" type="revolute">
    <parent link="Waist"/>
    <child link="RHipMot"/>
    <origin xyz="0 -0.023 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.9199" upper="0.7854" effort="55" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="RThighUpLeg">
    <inertial>
      <origin xyz="0.0012591632 -0.016896372 -0.058903336" rpy="0 0 0"/>
      <mass value="1.0246101"/>
      <inertia ixx="9.165719e-4" ixy="-1.4449904e-6" ixz="-1.6685011e-5"
               iyy="0.00104849584" iyz="2.5492874e-5" izz="6.8637197e-4"/>
    </inertial>
    <visual>
      <origin xyz="0.0012591632 -0.016896372 -0.058903336" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="RHipLat" type="revolute">
    <parent link="RHipMot"/>
    <child link="RThighUpLeg"/>
    <origin xyz="0 -0.0496 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.0472" upper="0.4363" effort="50" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="RThighLowLeg">
    <inertial>
      <origin xyz="9.8720058e-4 6.7037262e-4 -0.075716843" rpy="0 0 0"/>
      <mass value="1.7001134"/>
      <inertia ixx="0.0038979546" ixy="1.7802399e-6" ixz="2.6403262e-5"
               iyy="0.0039360845" iyz="4.522711e-5" izz="9.0218711e-4"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.12"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.12"/></geometry>
      <material name="comand_body"><color rgba="0.75 0.75 0.78 1"/></material>
    </visual>
  </link>
  <joint name="RHipYaw" type="revolute">
    <parent link="RThighUpLeg"/>
    <child link="RThighLowLeg"/>
    <origin xyz="0 0 -0.1024" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.8727" upper="0.8727" effort="30" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="RLowLeg">
    <inertial>
      <origin xyz="0.0024612666 -0.0053099614 -0.08598948" rpy="0 0 0"/>
      <mass value="1.4098179"/>
      <inertia ixx="0.0040604004" ixy="1.1227206e-5" ixz="1.2260973e-5"
               iyy="0.004005652855" iyz="5.1899176e-4" izz="0.0012414054"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.12"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.12"/></geometry>
      <material name="comand_body"><color rgba="0.75 0.75 0.78 1"/></material>
    </visual>
  </link>
  <joint name="RKneeSag" type="revolute">
    <parent link="RThighLowLeg"/>
    <child link="RLowLeg"/>
    <origin xyz="0 0 -0.1234" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.1745" upper="1.9199" effort="55" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="RFootmot">
    <inertial>
      <origin xyz="8.8067281e-4 -9.2224881e-4 2.3038476e-4" rpy="0 0 0"/>
      <mass value="0.72992131"/>
      <inertia ixx="3.2034425e-4" ixy="7.6346303e-6" ixz="2.5430158e-7"
               iyy="3.6584358e-4" iyz="-3.6889276e-6" izz="3.6065156e-4"/>
    </inertial>
    <visual>
      <origin xyz="8.8067281e-4 -9.2224881e-4 2.3038476e-4" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="RAnkLat" type="revolute">
    <parent link="RLowLeg"/>
    <child link="RFootmot"/>
    <origin xyz="0 0 -0.201" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.6109" upper="0.6109" effort="50" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <!-- Foot: origin on the ankle axes. Box 0.2 x 0.1 x 0.04 m, bottom face on r_sole. -->
  <link name="RFoot">
    <inertial>
      <origin xyz="0.0096921046 -0.0090460227 -0.043062308" rpy="0 0 0"/>
      <mass value="0.66646684"/>
      <inertia ixx="0.0012944808" ixy="-9.2387693e-5" ixz="2.0080105e-4"
               iyy="0.0015851846" iyz="2.7599327e-4" izz="0.0013326766"/>
    </inertial>
    <collision>
      <origin xyz="0.03 0 -0.07" rpy="0 0 0"/>
      <geometry><box size="0.2 0.1 0.04"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.03 0 -0.07" rpy="0 0 0"/>
      <geometry><box size="0.2 0.1 0.04"/></geometry>
      <material name="comand_foot"><color rgba="0.15 0.35 0.75 1"/></material>
    </visual>
  </link>
  <joint name="RAnkSag" type="revolute">
    <parent link="RFootmot"/>
    <child link="RFoot"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.2217" upper="1.2217" effort="55" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="r_ankle"/>
  <joint name="r_ankle_joint" type="fixed">
    <parent link="RFoot"/>
    <child link="r_ankle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <!-- Sole: 0.09 m below the ankle; the contact rectangle is x -0.07..0.13, y -0.05..0.05. -->
  <link name="r_sole"/>
  <joint name="r_sole_joint" type="fixed">
    <parent link="RFoot"/>
    <child link="r_sole"/>
    <origin xyz="0 0 -0.09" rpy="0 0 0"/>
  </joint>
  <link name="r_toe"/>
  <joint name="r_toe_joint" type="fixed">
    <parent link="r_sole"/>
    <child link="r_toe"/>
    <origin xyz="0.13 0 0" rpy="0 0 0"/>
  </joint>

  <!-- ================================================================================ -->
  <!-- Left leg: mirror of the right leg.                                              -->
  <!-- ================================================================================ -->
  <link name="LHipMot">
    <inertial>
      <origin xyz="-3.269678e-4 0.023587321 -2.6496509e-4" rpy="0 0 0"/>
      <mass value="0.89258227"/>
      <inertia ixx="4.7672294e-4" ixy="3.9936567e-6" ixz="-2.4802574e-6"
               iyy="5.458038e-4" iyz="3.3389575e-6" izz="5.126859e-4"/>
    </inertial>
    <visual>
      <origin xyz="-3.269678e-4 0.023587321 -2.6496509e-4" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="LHipSag" type="revolute">
    <parent link="Waist"/>
    <child link="LHipMot"/>
    <origin xyz="0 0.023 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.9199" upper="0.7854" effort="55" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="LThighUpLeg">
    <inertial>
      <origin xyz="0.0012591632 0.016896372 -0.058903336" rpy="0 0 0"/>
      <mass value="1.0246101"/>
      <inertia ixx="9.165719e-4" ixy="1.4449904e-6" ixz="-1.6685011e-5"
               iyy="0.00104849584" iyz="-2.5492874e-5" izz="6.8637197e-4"/>
    </inertial>
    <visual>
      <origin xyz="0.0012591632 0.016896372 -0.058903336" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="LHipLat" type="revolute">
    <parent link="LHipMot"/>
    <child link="LThighUpLeg"/>
    <origin xyz="0 0.0496 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.4363" upper="1.0472" effort="50" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="LThighLowLeg">
    <inertial>
      <origin xyz="9.8720058e-4 -6.7037262e-4 -0.075716843" rpy="0 0 0"/>
      <mass value="1.7001134"/>
      <inertia ixx="0.0038979546" ixy="-1.7802399e-6" ixz="2.6403262e-5"
               iyy="0.0039360845" iyz="-4.522711e-5" izz="9.0218711e-4"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.12"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.12"/></geometry>
      <material name="comand_body"><color rgba="0.75 0.75 0.78 1"/></material>
    </visual>
  </link>
  <joint name="LHipYaw" type="revolute">
    <parent link="LThighUpLeg"/>
    <child link="LThighLowLeg"/>
    <origin xyz="0 0 -0.1024" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.8727" upper="0.8727" effort="30" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="LLowLeg">
    <inertial>
      <origin xyz="0.0024612666 0.0053099614 -0.085989484" rpy="0 0 0"/>
      <mass value="1.4098179"/>
      <inertia ixx="0.0040604004" ixy="-1.1227206e-5" ixz="1.2260973e-5"
               iyy="0.004005652855" iyz="-5.1899176e-4" izz="0.0012414054"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.12"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.12"/></geometry>
      <material name="comand_body"><color rgba="0.75 0.75 0.78 1"/></material>
    </visual>
  </link>
  <joint name="LKneeSag" type="revolute">
    <parent link="LThighLowLeg"/>
    <child link="LLowLeg"/>
    <origin xyz="0 0 -0.1234" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.1745" upper="1.9199" effort="55" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="LFootmot">
    <inertial>
      <origin xyz="8.8067281e-4 9.2224881e-4 2.3038476e-4" rpy="0 0 0"/>
      <mass value="0.72992131"/>
      <inertia ixx="3.2034425e-4" ixy="-7.6346303e-6" ixz="2.5430158e-7"
               iyy="3.6584358e-4" iyz="3.6889276e-6" izz="3.6065156e-4"/>
    </inertial>
    <visual>
      <origin xyz="8.8067281e-4 9.2224881e-4 2.3038476e-4" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="comand_motor"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>
  <joint name="LAnkLat" type="revolute">
    <parent link="LLowLeg"/>
    <child link="LFootmot"/>
    <origin xyz="0 0 -0.201" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.6109" upper="0.6109" effort="50" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <!-- Foot: origin on the ankle axes. Box 0.2 x 0.1 x 0.04 m, bottom face on l_sole. -->
  <link name="LFoot">
    <inertial>
      <origin xyz="0.0096921046 0.0090460227 -0.043062308" rpy="0 0 0"/>
      <mass value="0.66646684"/>
      <inertia ixx="0.0012944808" ixy="9.2387693e-5" ixz="2.0080105e-4"
               iyy="0.0015851846" iyz="-2.7599327e-4" izz="0.0013326766"/>
    </inertial>
    <collision>
      <origin xyz="0.03 0 -0.07" rpy="0 0 0"/>
      <geometry><box size="0.2 0.1 0.04"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.03 0 -0.07" rpy="0 0 0"/>
      <geometry><box size="0.2 0.1 0.04"/></geometry>
      <material name="comand_foot"><color rgba="0.15 0.35 0.75 1"/></material>
    </visual>
  </link>
  <joint name="LAnkSag" type="revolute">
    <parent link="LFootmot"/>
    <child link="LFoot"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.2217" upper="1.2217" effort="55" velocity="6.0"/>
    <dynamics damping="0.1" friction="0.05"/>
  </joint>

  <link name="l_ankle"/>
  <joint name="l_ankle_joint" type="fixed">
    <parent link="LFoot"/>
    <child link="l_ankle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <!-- Sole: 0.09 m below the ankle; the contact rectangle is x -0.07..0.13, y -0.05..0.05. -->
  <link name="l_sole"/>
  <joint name="l_sole_joint" type="fixed">
    <parent link="LFoot"/>
    <child link="l_sole"/>
    <origin xyz="0 0 -0.09" rpy="0 0 0"/>
  </joint>
  <link name="l_toe"/>
  <joint name="l_toe_joint" type="fixed">
    <parent link="l_sole"/>
    <child link="l_toe"/>
    <origin xyz="0.13 0 0" rpy="0 0 0"/>
  </joint>

</robot>
